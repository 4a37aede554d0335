/* COBA's fused batch loop in C: the same arithmetic as _coba_kernels.coba_fused (numba), without
 * numba's start-up (about 0.3 s to import it and load a cached kernel). Built at install time when
 * a C compiler is there; stiffcli falls back to the numba kernel otherwise.
 *
 * And the model plant's displacement under the command, COBA's regressor (eq. 4.9), by the doubling
 * scan of stiffcli.estimators.recursions.unit_displacement: its numpy passes, reordered to run a
 * block of the log at a time in cache, and its cumulative sum fused; every element sees the same
 * products and sums in the same order, so the bits are numpy's.
 *
 * Compiled without floating-point contraction (-ffp-contract=off): every product and sum is rounded
 * as in Python and numba, so the three kernels give the same bits.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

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

/* The plant's input v_k = u_{k - head} (0 before head), as numpy builds it. */
static double plant_input(const double *u, Py_ssize_t k, Py_ssize_t head) { return k >= head ? u[k - head] : 0.0; }

/* The doubling scan of V_k = g1 v_k: passes V_k += w_p V_{k-s_p} (s_p = 2^p, over the values
 * before the pass). For the passes with s_p < SMALL_SHIFT a block [lo, hi) depends only on the
 * values of [lo - H, hi) before the scan (H = the sum of those shifts), so the blocks are done from
 * the last one back, each on its window filled from u in cache, and written out once. */
#define BLOCK 32768
#define SMALL_SHIFT 4096

static void scan_pass(double *V, Py_ssize_t n, Py_ssize_t s, double w)
{
    for (Py_ssize_t k = n - 1; k >= s; --k) /* downwards: V[k - s] is still the value before the pass */
        V[k] = V[k] + w * V[k - s];
}

static void fill_scaled_input(double *dst, Py_ssize_t from, Py_ssize_t to, const double *u, Py_ssize_t head,
                              double g1)
{
    for (Py_ssize_t k = from; k < to; ++k)
        dst[k - from] = g1 * plant_input(u, k, head);
}

static int decay_scan(double *V, Py_ssize_t N, const double *u, Py_ssize_t head, double g1, const double *w,
                      int passes)
{
    int small = 0;
    while (small < passes && ((Py_ssize_t)1 << small) < SMALL_SHIFT)
        ++small;
    Py_ssize_t halo = ((Py_ssize_t)1 << small) - 1;
    if (small > 0 && N > BLOCK) {
        double *buf = (double *)malloc(sizeof(double) * (size_t)(BLOCK + halo));
        if (buf == NULL)
            return -1;
        for (Py_ssize_t hi = N; hi > 0;) {
            Py_ssize_t lo = hi > BLOCK ? hi - BLOCK : 0;
            Py_ssize_t from = lo > halo ? lo - halo : 0;
            Py_ssize_t n = hi - from;
            fill_scaled_input(buf, from, hi, u, head, g1);
            /* from a window inside the log, buf[j] for j < s lacks its term: only j >= halo is kept */
            for (int p = 0; p < small; ++p)
                scan_pass(buf, n, (Py_ssize_t)1 << p, w[p]);
            memcpy(V + lo, buf + (lo - from), sizeof(double) * (size_t)(hi - lo));
            hi = lo;
        }
        free(buf);
    } else {
        fill_scaled_input(V, 0, N, u, head, g1);
        for (int p = 0; p < small; ++p)
            scan_pass(V, N, (Py_ssize_t)1 << p, w[p]);
    }
    for (int p = small; p < passes; ++p)
        scan_pass(V, N, (Py_ssize_t)1 << p, w[p]);
    return 0;
}

/* X = cumsum(step), step_0 = g0 v_0, step_k = g0 v_k + a V_{k-1}, written over V (VX holds V on
 * entry, X on return: each V_k is read before X_k takes its place). */
static void displacement_loop(const double *u, Py_ssize_t head, double *VX, Py_ssize_t N, double a, double g0)
{
    if (N == 0)
        return;
    double V_prev = VX[0];
    double x = g0 * plant_input(u, 0, head);
    VX[0] = x;
    for (Py_ssize_t k = 1; k < N; ++k) {
        double V_k = VX[k];
        double step = g0 * plant_input(u, k, head) + a * V_prev;
        x = x + step;
        VX[k] = x;
        V_prev = V_k;
    }
}

static PyObject *unit_displacement(PyObject *self, PyObject *args)
{
    PyObject *ou, *ow, *oX;
    Py_ssize_t head;
    double a, g0, g1;
    if (!PyArg_ParseTuple(args, "OnOdddO:unit_displacement", &ou, &head, &ow, &a, &g0, &g1, &oX))
        return NULL;
    Py_buffer u, w, X;
    int got = 0;
    PyObject *result = NULL;
    if (PyObject_GetBuffer(ou, &u, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0)
        goto done;
    got = 1;
    if (PyObject_GetBuffer(ow, &w, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0)
        goto done;
    got = 2;
    if (PyObject_GetBuffer(oX, &X, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | PyBUF_WRITABLE) < 0)
        goto done;
    got = 3;
    if (!is_float64_vector(&u, "u") || !is_float64_vector(&w, "powers") || !is_float64_vector(&X, "X"))
        goto done;
    Py_ssize_t N = u.shape[0];
    Py_ssize_t passes = w.shape[0];
    if (head < 0 || X.shape[0] != N || passes > 62 || (passes > 0 && ((Py_ssize_t)1 << (passes - 1)) >= N)) {
        PyErr_SetString(PyExc_ValueError, "unit_displacement: X needs len(u) samples, head >= 0, and every "
                                          "pass's shift 2^p must be < len(u)");
        goto done;
    }
    if (X.buf == u.buf && N > 0) {
        PyErr_SetString(PyExc_ValueError, "unit_displacement: X must not be u");
        goto done;
    }
    int failed;
    Py_BEGIN_ALLOW_THREADS
    failed = decay_scan((double *)X.buf, N, (const double *)u.buf, head, g1, (const double *)w.buf, (int)passes);
    if (!failed)
        displacement_loop((const double *)u.buf, head, (double *)X.buf, N, a, g0);
    Py_END_ALLOW_THREADS
    if (failed) {
        PyErr_NoMemory();
        goto done;
    }
    result = Py_None;
    Py_INCREF(result);
done:
    if (got >= 3)
        PyBuffer_Release(&X);
    if (got >= 2)
        PyBuffer_Release(&w);
    if (got >= 1)
        PyBuffer_Release(&u);
    return result;
}

static PyMethodDef methods[] = {
    {"coba_fused", coba_fused, METH_VARARGS,
     "coba_fused(y, v, head, p, b_s0, b_s1, c, z_e, g_min, initial, estimate, quality)\n\n"
     "Fill estimate and quality in place; see stiffcli.estimators._coba_kernels.coba_fused."},
    {"unit_displacement", unit_displacement, METH_VARARGS,
     "unit_displacement(u, head, powers, a, g0, g1, X)\n\n"
     "Fill X with the displacement of the scan of g1 v (v_k = u_{k-head}, 0 before; V_k += powers[p] "
     "V_{k-2^p}, p = 0, 1, ...); see "
     "stiffcli.estimators.recursions.unit_displacement."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_coba_c", "COBA's fused batch loop and its regressor's scan, compiled.", -1,
                                    methods};

PyMODINIT_FUNC PyInit__coba_c(void) { return PyModule_Create(&module); }
