// Plain-number CSV text to float64 columns and back, on every core and without the GIL.
//
// Reading: a cell of at most 19 significant digits without an exponent is one correctly rounded
// division (exact_quotient); std::from_chars (correctly rounded, as polars' and pandas' readers)
// reads the rest. read_plain accepts only the plainest files (see its comment) and returns False
// for anything else, which the Python readers then define. Writing: the shortest digits that read
// back to the same double, found on exact 128-bit products in the fixed-point range
// (shortest_regular) and by std::to_chars beyond it, laid out as polars' CSV writer does
// (stiffcli/io/csv.py says how), so that the text is the same with or without this module.
// The text is assembled in little-endian words.

#define PY_SSIZE_T_CLEAN
#include <Python.h>

#if defined(__unix__) || defined(__APPLE__)
#define STIFFCLI_MMAP 1
#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>
#ifndef MAP_POPULATE
#define MAP_POPULATE 0
#endif
#endif

#include <algorithm>
#include <atomic>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cerrno>
#include <cfloat>
#include <cstring>
#include <memory>
#include <string>
#include <system_error>
#include <thread>
#include <vector>

#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ != __ORDER_LITTLE_ENDIAN__
#error "_csvio assembles text in little-endian words; stiffcli falls back to polars without it"
#endif

namespace {

// ---------------------------------------------------------------- reading

// Powers of ten that a double (up to 10^22) or an x87 extended double (up to 10^27: 5^27 < 2^63)
// holds exactly.
constexpr double kExactPow10[] = {1e0,  1e1,  1e2,  1e3,  1e4,  1e5,  1e6,  1e7,  1e8,  1e9,  1e10, 1e11,
                                  1e12, 1e13, 1e14, 1e15, 1e16, 1e17, 1e18, 1e19, 1e20, 1e21, 1e22};
#if LDBL_MANT_DIG == 64
constexpr long double kExactPow10L[] = {1e0L,  1e1L,  1e2L,  1e3L,  1e4L,  1e5L,  1e6L,  1e7L,  1e8L,  1e9L,
                                        1e10L, 1e11L, 1e12L, 1e13L, 1e14L, 1e15L, 1e16L, 1e17L, 1e18L, 1e19L,
                                        1e20L, 1e21L, 1e22L, 1e23L, 1e24L, 1e25L, 1e26L, 1e27L};
#endif

inline bool is_digit(char c) { return static_cast<unsigned char>(c - '0') < 10; }

// Whether the 8 bytes of w (little-endian) are all ASCII digits: each byte's high nibble is 3 and
// adding 6 to it does not carry into the high nibble.
inline bool eight_are_digits(uint64_t w) {
    return ((w & 0xF0F0F0F0F0F0F0F0) | (((w + 0x0606060606060606) & 0xF0F0F0F0F0F0F0F0) >> 4)) ==
           0x3333333333333333;
}

// The value of 8 ASCII digits (the first byte the most significant) in three multiplications:
// pairs of digits, then pairs of pairs, then the two halves.
inline uint32_t eight_digit_value(uint64_t w) {
    w -= 0x3030303030303030;
    w = w * 10 + (w >> 8);  // byte 2k: digits 2k and 2k+1 as a number below 100
    const uint64_t pairs = w & 0x000000FF000000FF, next = (w >> 16) & 0x000000FF000000FF;
    return static_cast<uint32_t>((pairs * (100 + (1000000ull << 32)) + next * (1 + (10000ull << 32))) >> 32);
}

// Digits from q on, appended to *m (wrapping past 19 digits, which the caller refuses) and counted
// in *count; returns the position after the last digit.
inline const char* append_digits(const char* q, const char* end, uint64_t* m, int* count) {
    uint64_t v = *m;
    int n = *count;
    while (end - q >= 8) {
        uint64_t w;
        std::memcpy(&w, q, 8);
        if (!eight_are_digits(w)) break;
        v = v * 100000000 + eight_digit_value(w);
        q += 8;
        n += 8;
    }
    for (; q < end && is_digit(*q); ++q, ++n) v = v * 10 + static_cast<unsigned>(*q - '0');
    *m = v;
    *count = n;
    return q;
}

// The decimal m * 10^-k correctly rounded, where one rounding makes it so; false otherwise.
//
// Clinger's fast path: m < 2^53 and 10^k (k <= 22) are doubles, and one division rounds once. On
// x87 (64-bit significands) m < 2^64 and 10^k (k <= 27) are exact too, and the quotient rounded to
// 64 bits, then to 53, is the quotient rounded to 53 unless the 64-bit one lies exactly halfway
// between two doubles (its low 11 bits 10000000000): no halfway point can lie strictly between
// the quotient and its nearest 64-bit value, which is nearer. That one case is left to from_chars.
inline bool exact_quotient(uint64_t m, int k, double* out) {
    if (m <= (uint64_t{1} << 53) && k <= 22) {
        *out = static_cast<double>(m) / kExactPow10[k];
        return true;
    }
#if LDBL_MANT_DIG == 64
    if (k <= 27) {
        const long double q = static_cast<long double>(m) / kExactPow10L[k];
        uint64_t significand;
        std::memcpy(&significand, &q, sizeof significand);
        if ((significand & 0x7FF) == 0x400) return false;
        *out = static_cast<double>(q);
        return true;
    }
#endif
    return false;
}

// One cell: [-](digits[.digits] | .digits)[(e|E)[+-]digits], ended by ',' (more cells to come) or
// the end of the row. Anything else (a sign '+', spaces, quotes, inf, nan, an empty cell) is not
// plain. Returns the position after the cell's text, or nullptr.
//
// A cell of at most 19 significant digits without an exponent is read here (exact_quotient);
// std::from_chars reads the rest and any cell that exact_quotient cannot round, and defines where
// a cell ends.
const char* parse_cell(const char* p, const char* end, double* out) {
    const char* q = p;
    const bool negative = q < end && *q == '-';
    if (negative) ++q;
    if (q >= end || !(is_digit(*q) || *q == '.')) return nullptr;  // no inf, nan, +1
    const char* start = q;
    while (q < end && *q == '0') ++q;  // leading zeros are not significant
    bool any = q > start;
    uint64_t m = 0;
    int significant = 0, fraction = 0;
    q = append_digits(q, end, &m, &significant);
    any |= significant > 0;
    if (q < end && *q == '.') {
        const char* first = ++q;
        if (significant == 0) {
            while (q < end && *q == '0') ++q;
        }
        q = append_digits(q, end, &m, &significant);
        fraction = static_cast<int>(q - first);
        any |= fraction > 0;
    }
    double x;
    if (any && significant <= 19 && !(q < end && (*q == 'e' || *q == 'E')) && exact_quotient(m, fraction, &x)) {
        *out = negative ? -x : x;
        return q;
    }
    auto r = std::from_chars(p, end, *out, std::chars_format::general);
    if (r.ec != std::errc()) return nullptr;  // not a number, or beyond the range of a double
    return r.ptr;
}

struct Part {
    const char* begin;  // the first byte of this part's first row
    const char* end;    // one past its last row's line end (or the end of the text)
    Py_ssize_t first_row;
    Py_ssize_t rows;
};

// Rows of [begin, end): lines ended by '\n' (or "\r\n"), the last one possibly without it.
Py_ssize_t count_rows(const char* begin, const char* end) {
    Py_ssize_t n = 0;
    for (const char* p = begin; p < end;) {
        const void* nl = std::memchr(p, '\n', static_cast<size_t>(end - p));
        if (nl == nullptr) return n + 1;
        ++n;
        p = static_cast<const char*>(nl) + 1;
    }
    return n;
}

// Parse the rows of one part into the columns; false at the first row that is not plain.
bool parse_part(const Part& part, Py_ssize_t ncols, double* const* columns, const std::atomic<bool>& failed) {
    const char* p = part.begin;
    const char* end = part.end;
    for (Py_ssize_t row = part.first_row; row < part.first_row + part.rows; ++row) {
        if ((row & 0xFFFF) == 0 && failed.load(std::memory_order_relaxed)) return false;
        for (Py_ssize_t c = 0; c < ncols; ++c) {
            p = parse_cell(p, end, &columns[c][row]);
            if (p == nullptr) return false;
            const bool last = c + 1 == ncols;
            if (!last) {
                if (p >= end || *p != ',') return false;  // a missing field, or text after a number
                ++p;
                continue;
            }
            if (p < end && *p == '\r') ++p;
            if (p < end) {
                if (*p != '\n') return false;  // an extra field, or text after a number
                ++p;
            }
        }
    }
    return p == end;
}

// A file's bytes, mapped read-only (POSIX) or read into memory; ok false with errno set.
class FileText {
  public:
    explicit FileText(const char* path) {
#ifdef STIFFCLI_MMAP
        const int fd = ::open(path, O_RDONLY);
        if (fd < 0) return;
        struct stat info;
        if (::fstat(fd, &info) == 0) {
            size_ = static_cast<size_t>(info.st_size);
            ok_ = true;
            if (size_ > 0) {
                // populated at once: one call instead of a page fault per 4 KiB
                void* at = ::mmap(nullptr, size_, PROT_READ, MAP_PRIVATE | MAP_POPULATE, fd, 0);
                if (at == MAP_FAILED) {
                    ok_ = false;
                } else {
                    mapped_ = static_cast<const char*>(at);
                }
            }
        }
        const int saved = errno;
        ::close(fd);
        errno = saved;
#else
        FILE* fh = std::fopen(path, "rb");
        if (fh == nullptr) return;
        char chunk[1 << 16];
        size_t n;
        while ((n = std::fread(chunk, 1, sizeof chunk, fh)) > 0) copy_.append(chunk, n);
        ok_ = std::ferror(fh) == 0;
        std::fclose(fh);
        size_ = copy_.size();
#endif
    }
    ~FileText() {
#ifdef STIFFCLI_MMAP
        if (mapped_ != nullptr) ::munmap(const_cast<char*>(mapped_), size_);
#endif
    }
    FileText(const FileText&) = delete;
    FileText& operator=(const FileText&) = delete;
    bool ok() const { return ok_; }
    const char* begin() const { return mapped_ != nullptr ? mapped_ : copy_.data(); }
    const char* end() const { return begin() + size_; }

  private:
    bool ok_ = false;
    size_t size_ = 0;
    const char* mapped_ = nullptr;
    std::string copy_;
};

// Split the data rows into `threads` parts of about equal bytes, at line ends.
std::vector<Part> split_rows(const char* begin, const char* end, int threads) {
    std::vector<const char*> cuts{begin};
    const size_t size = static_cast<size_t>(end - begin);
    for (int k = 1; k < threads; ++k) {
        const char* at = std::max(begin + size * static_cast<size_t>(k) / static_cast<size_t>(threads), cuts.back());
        const void* nl = std::memchr(at, '\n', static_cast<size_t>(end - at));
        cuts.push_back(nl == nullptr ? end : static_cast<const char*>(nl) + 1);
    }
    cuts.push_back(end);
    std::vector<Part> parts(static_cast<size_t>(threads));
    std::vector<std::thread> pool;
    for (int k = 0; k < threads; ++k) {
        parts[k].begin = cuts[k];
        parts[k].end = cuts[k + 1];
        pool.emplace_back([&parts, k] { parts[k].rows = count_rows(parts[k].begin, parts[k].end); });
    }
    for (auto& t : pool) t.join();
    Py_ssize_t row = 0;
    for (auto& part : parts) {
        part.first_row = row;
        row += part.rows;
    }
    return parts;
}

// Writable C-contiguous float64 buffers of `rows` values each, one per column, from `allocate`.
bool column_buffers(PyObject* allocate, Py_ssize_t rows, Py_ssize_t ncols, std::vector<Py_buffer>* views) {
    PyObject* got = PyObject_CallFunction(allocate, "n", rows);
    if (got == nullptr) return false;
    PyObject* fast = PySequence_Fast(got, "read_plain: allocate must return a sequence");
    Py_DECREF(got);
    if (fast == nullptr) return false;
    bool ok = PySequence_Fast_GET_SIZE(fast) == ncols;
    for (Py_ssize_t c = 0; ok && c < ncols; ++c) {
        Py_buffer view;
        if (PyObject_GetBuffer(PySequence_Fast_GET_ITEM(fast, c), &view, PyBUF_WRITABLE | PyBUF_C_CONTIGUOUS) < 0) {
            Py_DECREF(fast);
            return false;
        }
        views->push_back(view);
        ok = view.len == rows * static_cast<Py_ssize_t>(sizeof(double));
    }
    Py_DECREF(fast);
    if (!ok) PyErr_SetString(PyExc_ValueError, "read_plain: allocate must return one float64 buffer of rows per column");
    return ok;
}

// read_plain(path: bytes, skip_lines: int, ncols: int, threads: int, allocate) -> bool
//
// Parse the data rows after the first `skip_lines` lines of the file into the `ncols` buffers that
// allocate(rows) returns (writable, C-contiguous, rows float64 each: numpy arrays), and return
// True; return False, without calling allocate, when there is no data row, and False after it when
// a row is not `ncols` plain cells (parse_cell) separated by ',' and ended by '\n' or "\r\n" (a
// blank line is not plain either).
PyObject* read_plain(PyObject*, PyObject* args) {
    const char* path;
    Py_ssize_t skip, ncols;
    int threads;
    PyObject* allocate;
    if (!PyArg_ParseTuple(args, "ynniO:read_plain", &path, &skip, &ncols, &threads, &allocate)) return nullptr;
    if (ncols < 1 || skip < 0 || threads < 1) {
        PyErr_SetString(PyExc_ValueError, "read_plain: ncols and threads must be positive, skip_lines >= 0");
        return nullptr;
    }
    FileText* text = nullptr;
    Py_BEGIN_ALLOW_THREADS
    text = new FileText(path);
    Py_END_ALLOW_THREADS
    std::unique_ptr<FileText> owned(text);
    if (!text->ok()) return PyErr_SetFromErrnoWithFilename(PyExc_OSError, path);

    const char* begin = text->begin();
    const char* end = text->end();
    for (Py_ssize_t k = 0; k < skip && begin < end; ++k) {
        const void* nl = std::memchr(begin, '\n', static_cast<size_t>(end - begin));
        begin = nl == nullptr ? end : static_cast<const char*>(nl) + 1;
    }
    if (begin >= end) Py_RETURN_FALSE;

    std::vector<Part> parts;
    Py_BEGIN_ALLOW_THREADS
    parts = split_rows(begin, end, threads);
    Py_END_ALLOW_THREADS
    const Py_ssize_t rows = parts.back().first_row + parts.back().rows;

    std::vector<Py_buffer> views;
    const bool allocated = column_buffers(allocate, rows, ncols, &views);
    std::vector<double*> columns;
    for (auto& view : views) columns.push_back(static_cast<double*>(view.buf));
    std::atomic<bool> failed{false};
    if (allocated) {
        Py_BEGIN_ALLOW_THREADS
        std::vector<std::thread> pool;
        for (const Part& part : parts) {
            pool.emplace_back([&, part] {
                if (!parse_part(part, ncols, columns.data(), failed)) failed.store(true);
            });
        }
        for (auto& t : pool) t.join();
        Py_END_ALLOW_THREADS
    }
    for (auto& view : views) PyBuffer_Release(&view);
    if (!allocated) return nullptr;
    return PyBool_FromLong(!failed.load());
}

// ---------------------------------------------------------------- writing

// "-1.7976931348623157e+308" and a delimiter is 25 bytes; format_value may write scratch bytes up to
// 34 past where it starts (words of 8 and 16 bytes), which kSlack leaves room for at the end of a block
constexpr size_t kMaxCell = 26;
constexpr size_t kSlack = 64;

// The 8 decimal digits of x < 10^8, zero-padded, as the bytes of a word in memory order (the first
// digit in the lowest byte), in parallel lanes: the halves of 4 digits in 32-bit lanes, split into
// pairs in 16-bit lanes, split into digits in bytes. Each lane divides by a multiplication and a
// shift that is exact for its range (v * 10486 >> 20 is v / 100 for v < 10^4, h * 103 >> 10 is
// h / 10 for h < 100), and no lane's product reaches the next lane's bits that are kept.
inline uint64_t ascii8(uint32_t x) {
    const uint64_t halves = (x / 10000) | (uint64_t{x % 10000} << 32);
    const uint64_t high_pairs = ((halves * 10486) >> 20) & ((uint64_t{0x7F} << 32) | 0x7F);
    const uint64_t pairs = high_pairs | ((halves - 100 * high_pairs) << 16);
    const uint64_t tens = ((pairs * 103) >> 10) & 0x000F000F000F000Full;
    return (tens | ((pairs - 10 * tens) << 8)) + 0x3030303030303030ull;
}

inline void store8(char* o, uint64_t word) { std::memcpy(o, &word, 8); }

constexpr uint64_t kPowers10[] = {1ull,
                                  10ull,
                                  100ull,
                                  1000ull,
                                  10000ull,
                                  100000ull,
                                  1000000ull,
                                  10000000ull,
                                  100000000ull,
                                  1000000000ull,
                                  10000000000ull,
                                  100000000000ull,
                                  1000000000000ull,
                                  10000000000000ull,
                                  100000000000000ull,
                                  1000000000000000ull,
                                  10000000000000000ull,
                                  100000000000000000ull,
                                  1000000000000000000ull};

// The number of decimal digits of 0 < x < 10^18.
inline int digit_count(uint64_t x) {
#if defined(__GNUC__) || defined(__clang__)
    const int bits = 64 - __builtin_clzll(x);
#else
    int bits = 0;
    for (uint64_t y = x; y != 0; y >>= 1) ++bits;
#endif
    const int t = (bits * 1233) >> 12;  // floor(log10(2^bits)), nearly: x has t or t + 1 digits
    return t + (x >= kPowers10[t]);
}

// The digits of 0 < x < 10^17, zero-padded to 24, as three words of text (ascii8) and zeros after:
// at(j) is the 8 bytes from byte j on, shifted out of two words in registers. Text is built from
// such words and stored 8 bytes at a time, never read back from memory: a load of bytes that
// smaller or other stores just wrote waits for them to reach the cache.
class DigitText {
  public:
    DigitText(uint64_t x, int n) {
        if (n <= 8) {
            w_[2] = ascii8(static_cast<uint32_t>(x));
        } else {
            w_[2] = ascii8(static_cast<uint32_t>(x % 100000000));
            const uint64_t rest = x / 100000000;
            if (n <= 16) {
                w_[1] = ascii8(static_cast<uint32_t>(rest));
            } else {
                w_[1] = ascii8(static_cast<uint32_t>(rest % 100000000));
                w_[0] = ascii8(static_cast<uint32_t>(rest / 100000000));
            }
        }
    }
    // 0 <= j < 40
    uint64_t at(int j) const {
        const int i = j >> 3, r = (j & 7) * 8;
        return (w_[i] >> r) | ((w_[i + 1] << 1) << (63 - r));  // two shifts: no shift by 64 where r is 0
    }

  private:
    uint64_t w_[6] = {0x3030303030303030ull, 0x3030303030303030ull, 0, 0, 0, 0};
};

// The n digits of x times 10^(point - n), fixed-point (-5 < point <= 16): 0.000ddd, dd.ddd or
// ddd00.0, from words of text (DigitText). o needs 40 bytes of room, of which the text uses at most 23.
inline char* fixed_point(uint64_t x, int n, int point, char* o) {
    const DigitText digits(x, n);
    const int first = 24 - n;  // the byte of the first digit
    if (point <= 0) {
        std::memcpy(o, "0.00000", 8);
        o += 2 - point;
        store8(o, digits.at(first));
        store8(o + 8, digits.at(first + 8));
        store8(o + 16, digits.at(first + 16));
        return o + n;
    }
    store8(o, digits.at(first));  // point <= 16 digits before the point
    store8(o + 8, digits.at(first + 8));
    if (n <= point) {
        std::memset(o + n, '0', 16);
        std::memcpy(o + point, ".0", 2);
        return o + point + 2;
    }
    o[point] = '.';
    store8(o + point + 1, digits.at(first + point));  // n - point <= 16 digits after it
    store8(o + point + 9, digits.at(first + point + 8));
    return o + n + 1;
}

constexpr double kPow10[] = {1e-5, 1e-4, 1e-3, 1e-2, 1e-1, 1e0,  1e1,  1e2,  1e3,  1e4,  1e5,
                             1e6,  1e7,  1e8,  1e9,  1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16};

constexpr uint64_t kPow5[] = {1ull,
                              5ull,
                              25ull,
                              125ull,
                              625ull,
                              3125ull,
                              15625ull,
                              78125ull,
                              390625ull,
                              1953125ull,
                              9765625ull,
                              48828125ull,
                              244140625ull,
                              1220703125ull,
                              6103515625ull,
                              30517578125ull,
                              152587890625ull,
                              762939453125ull,
                              3814697265625ull,
                              19073486328125ull,
                              95367431640625ull,
                              476837158203125ull,
                              2384185791015625ull};

// floor(log10(2^e)) for |e| < 1650 (78913 / 2^18 is log10(2) to 6 digits), rounding down for
// negative e too
inline int floor_log10_pow2(int e) {
    const int x = e * 78913;
    return x >= 0 ? x >> 18 : -((-x + (1 << 18) - 1) >> 18);
}

// The shortest decimal digits of v, 1e-5 <= |v| < 1e16, that read back to v (the nearest such
// one; a tie to even): an integer and the decimal exponent of its last digit.
//
// The digit removal of Ryu (U. Adams, "Ryu: fast float-to-string conversion", PLDI 2018) on
// exact products: in this range v * 10^s for s = 17 - floor(log10|v|) is (4m) * 5^s * 2^-shift
// with 4m < 2^55 and 5^s < 2^52, so the value and both bounds of the interval of decimals that
// read back to v are exact 128-bit integers shifted by a known amount: their floors and whether
// they are whole need no tables. At that scale the interval is more than 10 units wide, so at
// least one digit is removed, which makes the last removed digit decide the rounding.
void shortest_fixed(double v, uint64_t* digits, int* exponent) {
    typedef unsigned __int128 u128;
    uint64_t bits;
    std::memcpy(&bits, &v, sizeof bits);
    const uint64_t fraction = bits & ((uint64_t{1} << 52) - 1);
    const int biased = static_cast<int>((bits >> 52) & 0x7FF);
    const uint64_t m = fraction | (uint64_t{1} << 52);  // v = m * 2^(biased - 1075), v normal here
    const bool accept_bounds = (m & 1) == 0;            // a decimal on a bound reads back to v (to even)
    // the value and the bounds halfway to the neighbours, in units of 2^(biased - 1077); the lower
    // neighbour of a power of two is half as far
    const uint64_t mv = 4 * m, mp = 4 * m + 2, mm = 4 * m - 1 - (fraction != 0 ? 1 : 0);
    int e10 = floor_log10_pow2(biased - 1023);  // floor(log10|v|) or one less
    if (std::fabs(v) >= kPow10[e10 + 6]) ++e10;
    const int s = 17 - e10;                    // |v| * 10^s in [1e17, 1e18)
    const int shift = 1077 - biased - s;       // |v| * 10^s = mv * 5^s * 2^-shift
    const u128 xv = u128{mv} * kPow5[s], xp = u128{mp} * kPow5[s], xm = u128{mm} * kPow5[s];
    uint64_t vr, vp, vm;
    bool vr_whole = true, vm_whole = true, vp_whole = true;
    if (shift > 0) {
        const u128 low = (u128{1} << shift) - 1;
        vr = static_cast<uint64_t>(xv >> shift);
        vp = static_cast<uint64_t>(xp >> shift);
        vm = static_cast<uint64_t>(xm >> shift);
        vr_whole = (xv & low) == 0;
        vp_whole = (xp & low) == 0;
        vm_whole = (xm & low) == 0;
    } else {
        vr = static_cast<uint64_t>(xv << -shift);
        vp = static_cast<uint64_t>(xp << -shift);
        vm = static_cast<uint64_t>(xm << -shift);
    }
    // valid decimals n: vm < n <= vp, with n = vm too where the lower bound is whole and accepted
    bool vm_zeros = vm_whole && accept_bounds;  // vm is the lower bound itself, so far
    bool vr_zeros = vr_whole;                   // every digit removed below `last` was 0
    if (!accept_bounds && vp_whole) --vp;
    int removed = 0;
    unsigned last = 0;
    for (;;) {  // two digits at a time while both go: the steps of the loop below, taken twice
        const uint64_t vp100 = vp / 100, vm100 = vm / 100;
        if (vp100 <= vm100) break;
        const uint64_t vr100 = vr / 100;
        const unsigned two = static_cast<unsigned>(vr - 100 * vr100);
        vm_zeros &= vm - 100 * vm100 == 0;
        vr_zeros &= last == 0 && two % 10 == 0;
        last = two / 10;
        vr = vr100;
        vp = vp100;
        vm = vm100;
        removed += 2;
    }
    for (;;) {
        const uint64_t vp10 = vp / 10, vm10 = vm / 10;
        if (vp10 <= vm10) break;
        const uint64_t vr10 = vr / 10;
        vm_zeros &= vm - 10 * vm10 == 0;
        vr_zeros &= last == 0;
        last = static_cast<unsigned>(vr - 10 * vr10);
        vr = vr10;
        vp = vp10;
        vm = vm10;
        ++removed;
    }
    if (vm_zeros) {  // the lower bound itself may lose more digits
        for (;;) {
            const uint64_t vm10 = vm / 10;
            if (vm - 10 * vm10 != 0) break;
            const uint64_t vr10 = vr / 10;
            vr_zeros &= last == 0;
            last = static_cast<unsigned>(vr - 10 * vr10);
            vr = vr10;
            vp /= 10;
            vm = vm10;
            ++removed;
        }
    }
    if (vr_zeros && last == 5 && vr % 2 == 0) last = 4;  // exactly halfway: to even
    uint64_t out = vr + ((vr == vm && (!accept_bounds || !vm_zeros)) || last >= 5);
    while (out % 10 == 0) {  // rounding up can end in 0
        out /= 10;
        ++removed;
    }
    *digits = out;
    *exponent = removed - s;
}

// d without its trailing zeros (d > 0, d < 10^17), their number added to *exponent: 16, 8, 4, 2 and
// 1 at a time, so that 0 to 16 of them take five tests.
inline uint64_t without_trailing_zeros(uint64_t d, int* exponent) {
    if (d % 10000000000000000ull == 0) {
        d /= 10000000000000000ull;
        *exponent += 16;
    }
    if (d % 100000000 == 0) {
        d /= 100000000;
        *exponent += 8;
    }
    if (d % 10000 == 0) {
        d /= 10000;
        *exponent += 4;
    }
    if (d % 100 == 0) {
        d /= 100;
        *exponent += 2;
    }
    if (d % 10 == 0) {
        d /= 10;
        *exponent += 1;
    }
    return d;
}

// shortest_fixed for v = c * 2^q whose neighbours are equally far (c is not 2^52), on the same
// exact products: the choice of Schubfach (R. Giulietti, "The Schubfach way to render doubles",
// 2020). With 10^k <= 2^q < 10^(k+1), v / 10^k lies in an interval of decimals reading back to v
// that is 1 to 10 units wide: at most one multiple of 10 lies in it, and if one does, it is the
// shortest (its trailing zeros removed); else the shortest is the nearer of the two whole units
// around v that lie in it (a tie to even). Quantities are 4 times the units, rounded to odd: a
// product that is not whole becomes odd, which compares with multiples of 4 as the exact value.
void shortest_regular(uint64_t c, int q, uint64_t* digits, int* exponent) {
    typedef unsigned __int128 u128;
    const int k = floor_log10_pow2(q);  // -21 <= k <= 0 for 1e-5 <= |v| < 1e16
    const int shift = -k + q;           // 4 v / 10^k = 4c * 5^-k * 2^shift
    const auto scaled = [&](uint64_t m4) -> uint64_t {
        const u128 x = u128{m4} * kPow5[-k];
        if (shift >= 0) return static_cast<uint64_t>(x << shift);
        const u128 low = (u128{1} << -shift) - 1;
        return static_cast<uint64_t>(x >> -shift) | ((x & low) != 0 ? 1 : 0);
    };
    const uint64_t vb = scaled(4 * c), vbl = scaled(4 * c - 2), vbr = scaled(4 * c + 2);
    const uint64_t out = c & 1;  // the bounds read back to v (to even) only where c is even
    const uint64_t s = vb >> 2;
    const uint64_t sp10 = s / 10 * 10, tp10 = sp10 + 10;
    const bool upin = vbl + out <= sp10 << 2, wpin = (tp10 << 2) + out <= vbr;
    if (upin != wpin) {
        *exponent = k + 1;
        *digits = without_trailing_zeros((upin ? sp10 : tp10) / 10, exponent);
        return;
    }
    const uint64_t t = s + 1;
    const bool uin = vbl + out <= s << 2, win = (t << 2) + out <= vbr;
    *exponent = k;
    if (uin != win) {
        *digits = uin ? s : t;
        return;
    }
    const uint64_t mid = (s + t) << 1;  // 4 times halfway between s and t
    *digits = vb < mid || (vb == mid && (s & 1) == 0) ? s : t;
}

// One float as polars' CSV writer writes it: the shortest digits that read back to the same
// double, fixed-point for 1e-5 <= |v| < 1e16 (with ".0" after a whole number), else
// d.ddde-X / d.ddde+X; 0.0, -0.0, inf, -inf; NaN as nothing (an empty cell).
char* format_value(double v, char* o) {
    if (std::isnan(v)) return o;
    const double magnitude = std::fabs(v);
    if (magnitude >= 1e-5 && magnitude < 1e16) {
        uint64_t value;
        int exponent;
        uint64_t bits;
        std::memcpy(&bits, &v, sizeof bits);
        const uint64_t fraction = bits & ((uint64_t{1} << 52) - 1);
        if (fraction != 0) {
            const int q = static_cast<int>((bits >> 52) & 0x7FF) - 1075;
            shortest_regular(fraction | (uint64_t{1} << 52), q, &value, &exponent);
        } else {
            shortest_fixed(v, &value, &exponent);  // a power of two
        }
        const int n = digit_count(value);
        if (v < 0) *o++ = '-';
        return fixed_point(value, n, n + exponent, o);
    }
    if (std::isinf(v)) {
        const char* s = v < 0 ? "-inf" : "inf";
        const size_t n = std::strlen(s);
        std::memcpy(o, s, n);
        return o + n;
    }
    if (v == 0.0) {
        const char* s = std::signbit(v) ? "-0.0" : "0.0";
        const size_t n = std::strlen(s);
        std::memcpy(o, s, n);
        return o + n;
    }
    // the rest (below 1e-5, 1e16 and beyond): std::to_chars' shortest digits, laid out as polars does
    char sci[40];
    const auto r = std::to_chars(sci, sci + sizeof sci, v, std::chars_format::scientific);
    const char* p = sci;  // [-]d[.ddd]e(+|-)XX
    if (*p == '-') *o++ = *p++;
    char digits[24];
    int n = 0;
    for (; *p != 'e'; ++p) {
        if (*p != '.') digits[n++] = *p;
    }
    int exp = 0;
    const bool negative_exp = p[1] == '-';
    for (p += 2; p < r.ptr; ++p) exp = exp * 10 + (*p - '0');
    if (negative_exp) exp = -exp;
    *o++ = digits[0];
    if (n > 1) {
        *o++ = '.';
        std::memcpy(o, digits + 1, static_cast<size_t>(n - 1));
        o += n - 1;
    }
    *o++ = 'e';
    *o++ = exp < 0 ? '-' : '+';
    return std::to_chars(o, o + 8, exp < 0 ? -exp : exp).ptr;
}

// Rows a..b-1 of the columns as CSV text into `text` (its memory reused from block to block).
void format_block(const std::vector<const double*>& data, Py_ssize_t a, Py_ssize_t b, std::string* text) {
    const size_t need = static_cast<size_t>(b - a) * data.size() * kMaxCell + kSlack;
    if (text->size() < need) text->resize(need);
    char* o = text->data();
    for (Py_ssize_t i = a; i < b; ++i) {
        for (size_t c = 0; c < data.size(); ++c) {
            o = format_value(data[c][i], o);
            *o++ = c + 1 == data.size() ? '\n' : ',';
        }
    }
    text->resize(static_cast<size_t>(o - text->data()));
}

// The columns of a format call: C-contiguous float64 buffers of one length, held until destroyed.
class Columns {
  public:
    // false with a Python exception set where `seq` is not such a sequence
    bool take(PyObject* seq) {
        PyObject* fast = PySequence_Fast(seq, "columns must be a sequence");
        if (fast == nullptr) return false;
        const Py_ssize_t n = PySequence_Fast_GET_SIZE(fast);
        bool ok = n > 0;
        for (Py_ssize_t c = 0; ok && c < n; ++c) {
            Py_buffer view;
            if (PyObject_GetBuffer(PySequence_Fast_GET_ITEM(fast, c), &view, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0) {
                Py_DECREF(fast);
                return false;
            }
            views_.push_back(view);
            const bool f8 = view.itemsize == 8 && view.format != nullptr &&
                            (std::strcmp(view.format, "d") == 0 || std::strcmp(view.format, "=d") == 0 ||
                             std::strcmp(view.format, "<d") == 0);
            ok = f8 && (c == 0 || view.len == views_[0].len);
            data.push_back(static_cast<const double*>(view.buf));
        }
        Py_DECREF(fast);
        if (!ok) PyErr_SetString(PyExc_ValueError, "columns must be C-contiguous float64 buffers of one length");
        rows = ok ? views_[0].len / 8 : 0;
        return ok;
    }
    ~Columns() {
        for (auto& view : views_) PyBuffer_Release(&view);
    }
    std::vector<const double*> data;
    Py_ssize_t rows = 0;

  private:
    std::vector<Py_buffer> views_;
};

// format_rows(columns: sequence of float64 buffers of one length, lo: int, hi: int, threads: int)
//     -> bytes
//
// Rows lo..hi-1 as CSV text: the columns' values (format_value) separated by ',', each row ended
// by '\n'.
PyObject* format_rows(PyObject*, PyObject* args) {
    PyObject* seq;
    Py_ssize_t lo, hi;
    int threads;
    if (!PyArg_ParseTuple(args, "Onni:format_rows", &seq, &lo, &hi, &threads)) return nullptr;
    Columns columns;
    if (!columns.take(seq)) return nullptr;
    if (lo < 0 || hi < lo || hi > columns.rows || threads < 1) {
        PyErr_SetString(PyExc_ValueError, "format_rows: need 0 <= lo <= hi <= rows and threads >= 1");
        return nullptr;
    }
    const Py_ssize_t rows = hi - lo;
    const int k = static_cast<int>(std::max<Py_ssize_t>(1, std::min<Py_ssize_t>(threads, rows / 4096)));
    std::vector<std::string> pieces(static_cast<size_t>(k));
    Py_BEGIN_ALLOW_THREADS
    std::vector<std::thread> pool;
    for (int part = 0; part < k; ++part) {
        pool.emplace_back([&, part] {
            format_block(columns.data, lo + rows * part / k, lo + rows * (part + 1) / k, &pieces[part]);
        });
    }
    for (auto& t : pool) t.join();
    Py_END_ALLOW_THREADS
    size_t total = 0;
    for (const auto& piece : pieces) total += piece.size();
    PyObject* result = PyBytes_FromStringAndSize(nullptr, static_cast<Py_ssize_t>(total));
    if (result == nullptr) return nullptr;
    char* o = PyBytes_AS_STRING(result);
    for (const auto& piece : pieces) {
        std::memcpy(o, piece.data(), piece.size());
        o += piece.size();
    }
    return result;
}

#ifdef STIFFCLI_MMAP
// All of `text` to the file descriptor; false with errno set.
bool write_all(int fd, const std::string& text) {
    const char* p = text.data();
    size_t left = text.size();
    while (left > 0) {
        const ssize_t n = ::write(fd, p, left);
        if (n < 0) {
            if (errno == EINTR) continue;
            return false;
        }
        p += n;
        left -= static_cast<size_t>(n);
    }
    return true;
}

constexpr Py_ssize_t kBlockRows = 1 << 15;

// write_rows(fd: int, columns: sequence of float64 buffers of one length, threads: int) -> None
//
// Every row of the columns as format_rows formats it, written to the file descriptor in blocks of
// rows: `threads` blocks are formatted side by side into buffers that are reused (no fresh memory
// per block) while the blocks before them are written. Raises OSError if a write fails.
PyObject* write_rows(PyObject*, PyObject* args) {
    int fd, threads;
    PyObject* seq;
    if (!PyArg_ParseTuple(args, "iOi:write_rows", &fd, &seq, &threads)) return nullptr;
    Columns columns;
    if (!columns.take(seq)) return nullptr;
    if (threads < 1) {
        PyErr_SetString(PyExc_ValueError, "write_rows: threads must be positive");
        return nullptr;
    }
    const Py_ssize_t rows = columns.rows;
    const int k = static_cast<int>(std::max<Py_ssize_t>(1, std::min<Py_ssize_t>(threads, rows / kBlockRows)));
    // two sets of k buffers: one is formatted while the other is written
    std::vector<std::string> buffers(static_cast<size_t>(2 * k));
    bool ok = true;
    Py_BEGIN_ALLOW_THREADS
    int set = 0;           // the set formatted in this round
    bool pending = false;  // the other set holds the blocks of the round before, not yet written
    for (Py_ssize_t lo = 0;; lo += k * kBlockRows, set ^= 1) {
        std::vector<std::thread> pool;
        for (int part = 0; part < k && lo + part * kBlockRows < rows; ++part) {
            const Py_ssize_t a = lo + part * kBlockRows, b = std::min(rows, a + kBlockRows);
            pool.emplace_back([&, a, b, part] { format_block(columns.data, a, b, &buffers[set * k + part]); });
        }
        if (pending) {
            for (int part = 0; part < k; ++part) {
                std::string& block = buffers[(set ^ 1) * k + part];
                ok = ok && write_all(fd, block);
                block.clear();  // keeps its memory for the round after
            }
        }
        for (auto& t : pool) t.join();
        pending = !pool.empty();
        if (!ok || !pending) break;
    }
    Py_END_ALLOW_THREADS
    if (!ok) return PyErr_SetFromErrno(PyExc_OSError);
    Py_RETURN_NONE;
}
#endif

PyMethodDef methods[] = {
    {"read_plain", read_plain, METH_VARARGS, "Plain-number CSV rows into float64 columns; False if not plain."},
    {"format_rows", format_rows, METH_VARARGS, "Rows of float64 columns as CSV text (bytes), as polars writes it."},
#ifdef STIFFCLI_MMAP
    {"write_rows", write_rows, METH_VARARGS, "Every row of float64 columns as CSV text, written to a file descriptor."},
#endif
    {nullptr, nullptr, 0, nullptr},
};

PyModuleDef module = {PyModuleDef_HEAD_INIT, "_csvio", "Plain-number CSV reading and writing.", -1, methods};

}  // namespace

PyMODINIT_FUNC PyInit__csvio(void) { return PyModule_Create(&module); }
