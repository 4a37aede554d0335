/* COBA's fused batch loop in C: the same arithmetic as _coba_kernels.coba_fused (numba), without
 * numba's start-up (about 0.3 s to import it and load a cached kernel). Built at install time when
 * a C compiler is there; stiffcli falls back to the numba kernel otherwise.
 *
 * Compiled without floating-point contraction (-ffp-contract=off): every product and sum is rounded
 * as in Python and numba, so the three kernels give the same bits.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>

/* e_k = p (y_k - y_{k-1}) + p e_{k-1}, s_k = b_s0 v_j + b_s1 v_{j-1} + c s_{k-1} (j = k - head),
 * g_k = s_k + p g_{k-1}, each in scipy.signal.lfilter's transposed direct form II; K_k = e_k / g_k
 * where |g_k| passes the gate, else K_{k-1}. */
static void coba_loop(const double *y, const double *v, Py_ssize_t N, Py_ssize_t head, double p, double b_s0,
                      double b_s1, double c, double z_e, double g_min, double initial, double *estimate,
                      double *quality)
{
    double held = initial;
    Py_ssize_t k = 0;
    Py_ssize_t stop = head < N ? head : N;
    for (; k < stop; ++k) {
        double x = y[k];
        double e = z_e + p * x;
        z_e = -p * x - (-p) * e;
        quality[k] = 0.0;
        estimate[k] = held;
    }
    double z_s = 0.0, z_g = 0.0;
    for (; k < N; ++k) {
        double x = y[k];
        double e = z_e + p * x;
        z_e = -p * x - (-p) * e;
        double u = v[k - head];
        double s = z_s + b_s0 * u;
        z_s = b_s1 * u - (-c) * s;
        double g = z_g + 1.0 * s;
        z_g = 0.0 * s - (-p) * g;
        double q = fabs(g);
        quality[k] = q;
        if (g_min > 0.0 ? q >= g_min : q > 0.0)
            held = e / g;
        estimate[k] = held;
    }
}

static int is_float64_vector(const Py_buffer *b, const char *name)
{
    const char *f = b->format;
    if (f != NULL && (*f == '@' || *f == '=' || (*f == '<' && PY_LITTLE_ENDIAN) || (*f == '>' && !PY_LITTLE_ENDIAN)))
        ++f; /* native byte order, however it is spelt */
    if (b->ndim != 1 || b->itemsize != sizeof(double) || f == NULL || strcmp(f, "d") != 0) {
        PyErr_Format(PyExc_TypeError, "%s must be a one-dimensional float64 array", name);
        return 0;
    }
    return 1;
}

static PyObject *coba_fused(PyObject *self, PyObject *args)
{
    PyObject *oy, *ov, *oest, *oq;
    Py_ssize_t head;
    double p, b_s0, b_s1, c, z_e, g_min, initial;
    if (!PyArg_ParseTuple(args, "OOndddddddOO:coba_fused", &oy, &ov, &head, &p, &b_s0, &b_s1, &c, &z_e, &g_min,
                          &initial, &oest, &oq))
        return NULL;
    Py_buffer y, v, est, q;
    int got = 0;
    PyObject *result = NULL;
    if (PyObject_GetBuffer(oy, &y, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0)
        goto done;
    got = 1;
    if (PyObject_GetBuffer(ov, &v, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0)
        goto done;
    got = 2;
    if (PyObject_GetBuffer(oest, &est, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | PyBUF_WRITABLE) < 0)
        goto done;
    got = 3;
    if (PyObject_GetBuffer(oq, &q, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | PyBUF_WRITABLE) < 0)
        goto done;
    got = 4;
    if (!is_float64_vector(&y, "y") || !is_float64_vector(&v, "v") || !is_float64_vector(&est, "estimate") ||
        !is_float64_vector(&q, "quality"))
        goto done;
    Py_ssize_t N = y.shape[0];
    if (head < 0 || est.shape[0] != N || q.shape[0] != N || v.shape[0] < (N > head ? N - head : 0)) {
        PyErr_SetString(PyExc_ValueError, "coba_fused: estimate and quality need len(y) samples, v len(y) - head");
        goto done;
    }
    Py_BEGIN_ALLOW_THREADS
    coba_loop((const double *)y.buf, (const double *)v.buf, N, head, p, b_s0, b_s1, c, z_e, g_min, initial,
              (double *)est.buf, (double *)q.buf);
    Py_END_ALLOW_THREADS
    result = Py_None;
    Py_INCREF(result);
done:
    if (got >= 4)
        PyBuffer_Release(&q);
    if (got >= 3)
        PyBuffer_Release(&est);
    if (got >= 2)
        PyBuffer_Release(&v);
    if (got >= 1)
        PyBuffer_Release(&y);
    return result;
}

static PyMethodDef methods[] = {
    {"coba_fused", coba_fused, METH_VARARGS,
     "coba_fused(y, v, head, p, b_s0, b_s1, c, z_e, g_min, initial, estimate, quality)\n\n"
     "Fill estimate and quality in place; see stiffcli.estimators._coba_kernels.coba_fused."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_coba_c", "COBA's fused batch loop, compiled.", -1,
                                    methods};

PyMODINIT_FUNC PyInit__coba_c(void) { return PyModule_Create(&module); }
