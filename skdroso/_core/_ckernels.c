/*
 * Compiled inner loops of the fly models: skdroso._core._ckernels.
 *
 * Loops that numpy and scipy can only run with large temporaries or 8 bytes
 * per projection entry; the Python side (skdroso/_core/kernels.py) builds
 * the layouts, checks every array, and falls back to numpy and scipy where
 * this module did not build. Both give the same bits:
 *
 * - project_one / project_many sum each neuron's pixels in the order of its
 *   indices, starting from 0.0f, in float32: the same additions, in the same
 *   order, as scipy's csr_matvec over the stacked projection (whose weights are
 *   1.0f). No multiplication happens, so no compiler can contract one into an
 *   FMA, and no -ffast-math is used.
 * - code_sums adds int8 weight rows into int16 or int32 integers: exact in any
 *   order (int16 only where no sum can overflow it).
 * - range_vote sums the members' scores inside their windows in the order of
 *   skdroso._core.vote.range_vote: members in blocks, each block summed member by
 *   member from its first, each block's sum then added to the total.
 * - floyd_indices draws the projection's pixel indices with the integer
 *   arithmetic of skdroso._core.encoding.fly_projection_indices (SplitMix64 of a
 *   counter, Lemire's multiply-shift, Floyd's algorithm, ascending order).
 *
 * Layout of the projection ("lanes"): neurons in groups of LANES consecutive
 * neurons; lanes[(g * c + j) * LANES + l] is the j-th pixel of neuron
 * g * LANES + l. One frame then runs LANES independent sums at once.
 *
 * The buffers come through the buffer protocol (no numpy headers are needed to
 * build), and the loops release the GIL so that threads can share a batch.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <stdint.h>

#define LANES 8

#if defined(_MSC_VER)
#define restrict __restrict
#endif

/* AVX2 clones with run-time dispatch where the toolchain supports it (GCC on
 * x86-64 Linux); plain portable code elsewhere. */
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__) && defined(__linux__)
#define SKD_CLONES __attribute__((target_clones("avx2", "default")))
#else
#define SKD_CLONES
#endif

/* F[s, g * LANES + l] = sum_j X[s, lanes[g, j, l]] */
SKD_CLONES
static void project_one(const float *restrict X, Py_ssize_t n_samples, Py_ssize_t n_features,
                        const uint16_t *restrict lanes, Py_ssize_t c, Py_ssize_t n_groups,
                        float *restrict F)
{
    for (Py_ssize_t s = 0; s < n_samples; s++) {
        const float *x = X + s * n_features;
        float *f = F + s * n_groups * LANES;
        for (Py_ssize_t g = 0; g < n_groups; g++) {
            const uint16_t *ix = lanes + g * c * LANES;
            float acc[LANES] = {0.0f};
            for (Py_ssize_t j = 0; j < c; j++) {
                for (int l = 0; l < LANES; l++) {
                    acc[l] += x[ix[j * LANES + l]];
                }
            }
            for (int l = 0; l < LANES; l++) {
                f[g * LANES + l] = acc[l];
            }
        }
    }
}

/* F[s, i] = sum_j XT[pixel_j(i), s]: the same sums, vectorised over samples
 * into `sums` (LANES x n_samples floats of scratch), then written row by row.
 * No restrict here: with it, GCC 12 at -O3 reorders the loops and runs 3x slower. */
SKD_CLONES
static void project_many(const float *XT, Py_ssize_t n_samples, const uint16_t *lanes,
                         Py_ssize_t c, Py_ssize_t n_groups, float *sums, float *F)
{
    Py_ssize_t width = n_groups * LANES;
    for (Py_ssize_t g = 0; g < n_groups; g++) {
        for (int l = 0; l < LANES; l++) {
            const uint16_t *ix = lanes + g * c * LANES + l;
            float *y = sums + l * n_samples;
            for (Py_ssize_t s = 0; s < n_samples; s++) {
                y[s] = 0.0f;
            }
            for (Py_ssize_t j = 0; j < c; j++) {
                const float *row = XT + (Py_ssize_t)ix[j * LANES] * n_samples;
                for (Py_ssize_t s = 0; s < n_samples; s++) {
                    y[s] += row[s];
                }
            }
        }
        /* the group's LANES activations are adjacent in every row of F */
        for (Py_ssize_t s = 0; s < n_samples; s++) {
            for (int l = 0; l < LANES; l++) {
                F[s * width + g * LANES + l] = sums[l * n_samples + s];
            }
        }
    }
}

/* out[m, s, k] = sum over j with codes[s, m, j] != 0 of W[m, j, k], with
 * accumulators of type ACC: int16 when n_active * 127 cannot overflow it (twice
 * the adds per instruction), int32 otherwise. */
#define DEFINE_CODE_SUMS(NAME, ACC)                                                             \
    SKD_CLONES                                                                                  \
    static void NAME(const int8_t *restrict W, Py_ssize_t n_members, Py_ssize_t n_neurons,     \
                     Py_ssize_t n_classes, const uint8_t *restrict codes, Py_ssize_t n_samples, \
                     ACC *restrict acc, float *restrict out)                                    \
    {                                                                                           \
        for (Py_ssize_t m = 0; m < n_members; m++) {                                            \
            /* member-major: one member's weights stay in cache over the samples */             \
            const int8_t *Wm = W + m * n_neurons * n_classes;                                   \
            for (Py_ssize_t s = 0; s < n_samples; s++) {                                        \
                const uint8_t *code = codes + (s * n_members + m) * n_neurons;                  \
                for (Py_ssize_t k = 0; k < n_classes; k++) {                                    \
                    acc[k] = 0;                                                                 \
                }                                                                               \
                for (Py_ssize_t j = 0; j < n_neurons; j++) {                                    \
                    if (code[j]) {                                                              \
                        const int8_t *row = Wm + j * n_classes;                                 \
                        for (Py_ssize_t k = 0; k < n_classes; k++) {                            \
                            acc[k] += row[k];                                                   \
                        }                                                                       \
                    }                                                                           \
                }                                                                               \
                float *o = out + (m * n_samples + s) * n_classes;                               \
                for (Py_ssize_t k = 0; k < n_classes; k++) {                                    \
                    o[k] = (float)acc[k];                                                       \
                }                                                                               \
            }                                                                                   \
        }                                                                                       \
    }

DEFINE_CODE_SUMS(code_sums16, int16_t)
DEFINE_CODE_SUMS(code_sums32, int32_t)

/* f[q, :] = sum over blocks of (sum over members d of the block of s[d, q, :]
 * inside [best_d - r, best_d + r]); best_d = first argmax of s[d, q, :], as numpy's
 * (a NaN counts as the maximum). `block` holds n_places floats of scratch. */
static void range_vote(const float *scores, Py_ssize_t n_members, Py_ssize_t n_queries,
                       Py_ssize_t n_places, Py_ssize_t r, Py_ssize_t members_per_block,
                       float *block, float *f)
{
    for (Py_ssize_t q = 0; q < n_queries; q++) {
        float *fq = f + q * n_places;
        for (Py_ssize_t i = 0; i < n_places; i++) {
            fq[i] = 0.0f;
        }
        for (Py_ssize_t lo = 0; lo < n_members; lo += members_per_block) {
            Py_ssize_t hi = lo + members_per_block < n_members ? lo + members_per_block : n_members;
            for (Py_ssize_t i = 0; i < n_places; i++) {
                block[i] = 0.0f;
            }
            for (Py_ssize_t d = lo; d < hi; d++) {
                const float *sd = scores + (d * n_queries + q) * n_places;
                Py_ssize_t best = 0;
                float top = sd[0];
                for (Py_ssize_t i = 1; i < n_places && top == top; i++) {
                    if (sd[i] > top || sd[i] != sd[i]) {
                        top = sd[i];
                        best = i;
                    }
                }
                Py_ssize_t first = best - r > 0 ? best - r : 0;
                Py_ssize_t last = best + r < n_places - 1 ? best + r : n_places - 1;
                for (Py_ssize_t i = first; i <= last; i++) {
                    block[i] += sd[i];
                }
            }
            for (Py_ssize_t i = 0; i < n_places; i++) {
                fq[i] += block[i];
            }
        }
    }
}

/* SplitMix64 finaliser (wrapping uint64 arithmetic), as skdroso._core.encoding._splitmix64 */
static inline uint64_t splitmix64(uint64_t z)
{
    z = (z ^ (z >> 30)) * UINT64_C(0xBF58476D1CE4E5B9);
    z = (z ^ (z >> 27)) * UINT64_C(0x94D049BB133111EB);
    return z ^ (z >> 31);
}

/* out[r, n, :] = the c distinct pixels of neuron n of seed r, ascending; `taken`
 * holds n_features zero bytes and is left zeroed. */
static void floyd_indices(const uint64_t *seeds, Py_ssize_t n_seeds, Py_ssize_t n_neurons,
                          Py_ssize_t n_features, Py_ssize_t c, uint8_t *taken, int32_t *out)
{
    /* sorting by a scan of the taken pixels costs n_features per neuron,
     * insertion sort about c * c / 4: take the cheaper */
    int scan = (double)n_features <= (double)c * (double)c / 4.0;
    for (Py_ssize_t r = 0; r < n_seeds; r++) {
        uint64_t root = splitmix64(seeds[r] ^ UINT64_C(0x9E3779B97F4A7C15));
        for (Py_ssize_t n = 0; n < n_neurons; n++) {
            int32_t *picks = out + (r * n_neurons + n) * c;
            uint64_t base = root + (uint64_t)n * (uint64_t)c;
            for (Py_ssize_t step = 0; step < c; step++) {
                uint64_t j = (uint64_t)(n_features - c + step);
                uint64_t h = splitmix64(base + (uint64_t)step) >> 32;
                uint64_t t = (h * (j + 1)) >> 32; /* uniform in [0, j] */
                if (taken[t]) {
                    t = j; /* Floyd: j itself is never taken yet */
                }
                taken[t] = 1;
                picks[step] = (int32_t)t;
            }
            if (scan) {
                Py_ssize_t k = 0;
                /* k < c keeps the writes inside this neuron's row; when k reaches
                 * c every taken pixel has been seen and cleared */
                for (Py_ssize_t p = 0; p < n_features && k < c; p++) {
                    /* branch-free: a tenth of the pixels are taken, at random */
                    picks[k] = (int32_t)p;
                    k += taken[p];
                    taken[p] = 0;
                }
            } else {
                for (Py_ssize_t a = 0; a < c; a++) {
                    taken[picks[a]] = 0;
                }
                for (Py_ssize_t a = 1; a < c; a++) {
                    int32_t v = picks[a];
                    Py_ssize_t b = a - 1;
                    while (b >= 0 && picks[b] > v) {
                        picks[b + 1] = picks[b];
                        b--;
                    }
                    picks[b + 1] = v;
                }
            }
        }
    }
}

/* Raise ValueError unless buffer `buf` holds exactly `n` items of `size` bytes. */
static int check_len(const Py_buffer *buf, Py_ssize_t n, Py_ssize_t size, const char *name)
{
    if (n < 0 || buf->len != n * size) {
        PyErr_Format(PyExc_ValueError, "%s has %zd bytes, expected %zd", name, buf->len,
                     n * size);
        return -1;
    }
    return 0;
}

/* Parse (X, n_samples, n_features, lanes, c, n_groups, F), check the lengths and
 * run the frame-by-frame (many == 0) or the batch kernel (X transposed). */
static PyObject *run_projection(PyObject *args, int many)
{
    Py_buffer X, lanes, F;
    Py_ssize_t n_samples, n_features, c, n_groups;
    if (!PyArg_ParseTuple(args, "y*nny*nnw*", &X, &n_samples, &n_features, &lanes, &c,
                          &n_groups, &F)) {
        return NULL;
    }
    PyObject *result = NULL;
    if (check_len(&X, n_samples * n_features, sizeof(float), many ? "XT" : "X") == 0 &&
        check_len(&lanes, n_groups * c * LANES, sizeof(uint16_t), "lanes") == 0 &&
        check_len(&F, n_samples * n_groups * LANES, sizeof(float), "F") == 0) {
        float *sums = many ? PyMem_RawMalloc((n_samples > 0 ? n_samples : 1) * LANES *
                                             sizeof(float))
                           : NULL;
        if (many && sums == NULL) {
            PyErr_NoMemory();
        } else {
            Py_BEGIN_ALLOW_THREADS
            if (many) {
                project_many(X.buf, n_samples, lanes.buf, c, n_groups, sums, F.buf);
            } else {
                project_one(X.buf, n_samples, n_features, lanes.buf, c, n_groups, F.buf);
            }
            Py_END_ALLOW_THREADS
            result = Py_None;
            Py_INCREF(result);
        }
        PyMem_RawFree(sums);
    }
    PyBuffer_Release(&X);
    PyBuffer_Release(&lanes);
    PyBuffer_Release(&F);
    return result;
}

static PyObject *py_project_one(PyObject *self, PyObject *args)
{
    return run_projection(args, 0);
}

static PyObject *py_project_many(PyObject *self, PyObject *args)
{
    return run_projection(args, 1);
}

static PyObject *py_code_sums(PyObject *self, PyObject *args)
{
    Py_buffer W, codes, out;
    Py_ssize_t n_members, n_neurons, n_classes, n_samples, max_active;
    if (!PyArg_ParseTuple(args, "y*nnny*nnw*", &W, &n_members, &n_neurons, &n_classes, &codes,
                          &n_samples, &max_active, &out)) {
        return NULL;
    }
    PyObject *result = NULL;
    if (check_len(&W, n_members * n_neurons * n_classes, 1, "W") == 0 &&
        check_len(&codes, n_samples * n_members * n_neurons, 1, "codes") == 0 &&
        check_len(&out, n_members * n_samples * n_classes, sizeof(float), "out") == 0) {
        /* int16 is exact while no sum can leave [-32767, 32767] */
        int narrow = max_active >= 0 && max_active <= INT16_MAX / 127;
        void *acc = PyMem_RawMalloc((n_classes > 0 ? n_classes : 1) *
                                    (narrow ? sizeof(int16_t) : sizeof(int32_t)));
        if (acc == NULL) {
            PyErr_NoMemory();
        } else {
            Py_BEGIN_ALLOW_THREADS
            if (narrow) {
                code_sums16(W.buf, n_members, n_neurons, n_classes, codes.buf, n_samples, acc,
                            out.buf);
            } else {
                code_sums32(W.buf, n_members, n_neurons, n_classes, codes.buf, n_samples, acc,
                            out.buf);
            }
            Py_END_ALLOW_THREADS
            PyMem_RawFree(acc);
            result = Py_None;
            Py_INCREF(result);
        }
    }
    PyBuffer_Release(&W);
    PyBuffer_Release(&codes);
    PyBuffer_Release(&out);
    return result;
}

static PyObject *py_range_vote(PyObject *self, PyObject *args)
{
    Py_buffer scores, f;
    Py_ssize_t n_members, n_queries, n_places, r, members_per_block;
    if (!PyArg_ParseTuple(args, "y*nnnnnw*", &scores, &n_members, &n_queries, &n_places, &r,
                          &members_per_block, &f)) {
        return NULL;
    }
    /* a window wider than the route is the whole route; the clamp also keeps
     * best + r from overflowing (undefined behaviour) for any r */
    if (r > n_places) {
        r = n_places;
    }
    PyObject *result = NULL;
    if (n_places < 1 || r < 0 || members_per_block < 1) {
        PyErr_SetString(PyExc_ValueError, "need n_places >= 1, r >= 0, members_per_block >= 1");
    } else if (check_len(&scores, n_members * n_queries * n_places, sizeof(float), "scores") == 0 &&
               check_len(&f, n_queries * n_places, sizeof(float), "f") == 0) {
        float *block = PyMem_RawMalloc(n_places * sizeof(float));
        if (block == NULL) {
            PyErr_NoMemory();
        } else {
            Py_BEGIN_ALLOW_THREADS
            range_vote(scores.buf, n_members, n_queries, n_places, r, members_per_block, block,
                       f.buf);
            Py_END_ALLOW_THREADS
            PyMem_RawFree(block);
            result = Py_None;
            Py_INCREF(result);
        }
    }
    PyBuffer_Release(&scores);
    PyBuffer_Release(&f);
    return result;
}

static PyObject *py_floyd_indices(PyObject *self, PyObject *args)
{
    Py_buffer seeds, out;
    Py_ssize_t n_seeds, n_neurons, n_features, c;
    if (!PyArg_ParseTuple(args, "y*nnnnw*", &seeds, &n_seeds, &n_neurons, &n_features, &c,
                          &out)) {
        return NULL;
    }
    PyObject *result = NULL;
    if (n_features < 1 || c < 1 || c > n_features || n_features > INT32_MAX) {
        PyErr_Format(PyExc_ValueError, "need 1 <= c <= n_features < 2**31, got c=%zd,"
                     " n_features=%zd", c, n_features);
    } else if (check_len(&seeds, n_seeds, sizeof(uint64_t), "seeds") == 0 &&
               check_len(&out, n_seeds * n_neurons * c, sizeof(int32_t), "out") == 0) {
        uint8_t *taken = PyMem_RawCalloc(n_features, 1);
        if (taken == NULL) {
            PyErr_NoMemory();
        } else {
            Py_BEGIN_ALLOW_THREADS
            floyd_indices(seeds.buf, n_seeds, n_neurons, n_features, c, taken, out.buf);
            Py_END_ALLOW_THREADS
            PyMem_RawFree(taken);
            result = Py_None;
            Py_INCREF(result);
        }
    }
    PyBuffer_Release(&seeds);
    PyBuffer_Release(&out);
    return result;
}

static PyMethodDef methods[] = {
    {"project_one", py_project_one, METH_VARARGS,
     "project_one(X, n_samples, n_features, lanes, c, n_groups, F): activations, frame by frame."},
    {"project_many", py_project_many, METH_VARARGS,
     "project_many(XT, n_samples, n_features, lanes, c, n_groups, F): activations of a batch"
     " from its transposed pixels."},
    {"code_sums", py_code_sums, METH_VARARGS,
     "code_sums(W, n_members, n_neurons, n_classes, codes, n_samples, max_active, out):"
     " integer logits; max_active bounds the ones of a code (int16 sums when exact)."},
    {"range_vote", py_range_vote, METH_VARARGS,
     "range_vote(scores, n_members, n_queries, n_places, r, members_per_block, f): the vote."},
    {"floyd_indices", py_floyd_indices, METH_VARARGS,
     "floyd_indices(seeds, n_seeds, n_neurons, n_features, c, out): projection indices."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "skdroso._core._ckernels",
    "Compiled inner loops of fly inference (see skdroso/_core/kernels.py).", -1, methods,
};

PyMODINIT_FUNC PyInit__ckernels(void)
{
    PyObject *m = PyModule_Create(&module);
    if (m != NULL && PyModule_AddIntConstant(m, "LANES", LANES) < 0) {
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
