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
 * - logits adds the int8 weight rows a code selects into int16 or int32
 *   integers (exact in any order; int16 only where no sum can overflow it), a
 *   block of classes at a time in registers, then scales and shifts them as
 *   numpy does: (float)sum * scale, rounded, + bias, rounded. setup.py
 *   compiles with -ffp-contract=off so that no compiler fuses the two into an
 *   FMA (one rounding instead of two).
 * - vote_members sums the members' scores inside their windows in the order of
 *   skdroso._core.kernels._range_vote_numpy: members in blocks, each block summed member by
 *   member from its first, each block's sum then added to the total.
 * - floyd_indices draws the projection's pixel indices with the integer
 *   arithmetic of skdroso._core.encoding.fly_projection_indices (SplitMix64 of a
 *   counter, Lemire's multiply-shift, Floyd's algorithm, ascending order).
 *   SplitMix64's constants come from the caller (one source of truth, in
 *   Python): this file holds none.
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
#include <float.h>
#include <math.h>
#include <stdint.h>
#include <string.h>

#define LANES 8

#if defined(_MSC_VER)
#define restrict __restrict
#endif

/* AVX2 clones with run-time dispatch where the toolchain supports it (GCC on
 * x86-64 Linux); plain portable code elsewhere. SKD_CLONES_512 adds an
 * AVX-512 clone, for loops that gain from 32 vector registers (not the
 * gathers of the projection: AVX-512 gathers are slower there). GCC 12 only
 * takes AVX-512 targets in the arch= spelling. */
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__) && defined(__linux__)
#define SKD_CLONES __attribute__((target_clones("avx2", "default")))
#define SKD_CLONES_512 __attribute__((target_clones("arch=x86-64-v4", "avx2", "default")))
#else
#define SKD_CLONES
#define SKD_CLONES_512
#endif

#if defined(__GNUC__)
#define SKD_INLINE static inline __attribute__((always_inline))
#else
#define SKD_INLINE static inline
#endif

/* Groups of LANES neurons whose sums the frame-by-frame projection runs side
 * by side: one group's LANES sums form one chain of dependent additions, and
 * the loads of several groups' pixels overlap (measured on this project's
 * benchmark model, 64 x 192 neurons of 205 pixels: the portable loop 0.75 ms
 * a frame for one group at a time, 0.55 for two; AVX2 gathers of two groups
 * 0.45, four 0.41, eight 0.41; docs/results.rst). */
#define GROUPS 4

/* f[g * LANES + l] = sum_j x[lanes[g, j, l]] for the groups [g0, g1), GROUPS
 * at a time where they fill the block: portable C that the compiler
 * vectorises where it can. */
SKD_CLONES
static void project_groups(const float *restrict x, const uint16_t *restrict lanes, Py_ssize_t c,
                           Py_ssize_t g0, Py_ssize_t g1, float *restrict f)
{
    for (Py_ssize_t g = g0; g < g1; g += GROUPS) {
        int n = g1 - g < GROUPS ? (int)(g1 - g) : GROUPS;
        float acc[GROUPS][LANES] = {{0.0f}};
        for (Py_ssize_t j = 0; j < c; j++) {
            for (int u = 0; u < n; u++) {
                const uint16_t *ix = lanes + ((g + u) * c + j) * LANES;
                for (int l = 0; l < LANES; l++) {
                    acc[u][l] += x[ix[l]];
                }
            }
        }
        for (int u = 0; u < n; u++) {
            for (int l = 0; l < LANES; l++) {
                f[(g + u) * LANES + l] = acc[u][l];
            }
        }
    }
}

#if defined(__GNUC__) && defined(__x86_64__)
#include <immintrin.h>
/* x86-64 loops written with intrinsics, each behind a run-time check of the
 * CPU and beside the portable loop that runs elsewhere */
#define SKD_X86 1
/* The pixels of one step of a group (LANES uint16 indices), gathered. */
__attribute__((target("avx2"))) SKD_INLINE __m256 gathered(const float *x, const uint16_t *step)
{
    __m128i pixels = _mm_loadu_si128((const __m128i *)step);
    return _mm256_i32gather_ps(x, _mm256_cvtepu16_epi32(pixels), 4);
}

/* The same pixels loaded one by one into the vector (vinsertps from
 * memory): on AMD's Zen 3 (AVX2) a vgatherdps of 8 pixels costs more than 8
 * loads. The indices come in two 64-bit loads and are taken apart in
 * registers, so that the load ports serve the pixels only. */
__attribute__((target("avx2"))) SKD_INLINE __m256 loaded(const float *x, const uint16_t *step)
{
    uint64_t lo, hi;
    memcpy(&lo, step, sizeof lo);
    memcpy(&hi, step + 4, sizeof hi);
    __m128 a = _mm_load_ss(x + (lo & 0xffff));
    __m128 b = _mm_load_ss(x + (hi & 0xffff));
    a = _mm_insert_ps(a, _mm_load_ss(x + (lo >> 16 & 0xffff)), 0x10);
    b = _mm_insert_ps(b, _mm_load_ss(x + (hi >> 16 & 0xffff)), 0x10);
    a = _mm_insert_ps(a, _mm_load_ss(x + (lo >> 32 & 0xffff)), 0x20);
    b = _mm_insert_ps(b, _mm_load_ss(x + (hi >> 32 & 0xffff)), 0x20);
    a = _mm_insert_ps(a, _mm_load_ss(x + (lo >> 48)), 0x30);
    b = _mm_insert_ps(b, _mm_load_ss(x + (hi >> 48)), 0x30);
    return _mm256_set_m128(b, a);
}

/* project_groups for whole blocks of GROUPS groups with AVX2, each step's
 * pixels by PIXELS (gathered or loaded): the compiler does not interleave the
 * groups' gathers by itself. The same additions in the same order (one IEEE
 * single addition a pixel). Returns the groups done. */
#define DEFINE_PROJECT_GROUPS(NAME, PIXELS)                                                     \
    __attribute__((target("avx2"))) static Py_ssize_t NAME(                                     \
        const float *x, const uint16_t *lanes, Py_ssize_t c, Py_ssize_t n_groups, float *f)     \
    {                                                                                           \
        Py_ssize_t g = 0;                                                                       \
        for (; g + GROUPS <= n_groups; g += GROUPS) {                                           \
            const uint16_t *ix = lanes + g * c * LANES;                                         \
            __m256 acc[GROUPS];                                                                 \
            for (int u = 0; u < GROUPS; u++) {                                                  \
                acc[u] = _mm256_setzero_ps();                                                   \
            }                                                                                   \
            for (Py_ssize_t j = 0; j < c; j++) {                                                \
                for (int u = 0; u < GROUPS; u++) {                                              \
                    acc[u] = _mm256_add_ps(acc[u], PIXELS(x, ix + (u * c + j) * LANES));        \
                }                                                                               \
            }                                                                                   \
            for (int u = 0; u < GROUPS; u++) {                                                  \
                _mm256_storeu_ps(f + (g + u) * LANES, acc[u]);                                  \
            }                                                                                   \
        }                                                                                       \
        return g;                                                                               \
    }

DEFINE_PROJECT_GROUPS(project_groups_avx2, gathered)
DEFINE_PROJECT_GROUPS(project_groups_loads, loaded)

#endif

/* The loops of project_one: the CPU's choice, or one forced (tests). */
enum { FRAME_AUTO, FRAME_PORTABLE, FRAME_GATHERS, FRAME_LOADS, FRAME_SCALAR, FRAME_BEXTR };

/* The indices of a step of a group as two 64-bit words (the loads serve the
 * pixels then; on AMD's Zen 3 the step's eight 16-bit loads cost 1.25 times
 * the time of the scalar projection below), little-endian machines only. */
#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__
#define SKD_STEP_WORDS 1
#endif

/* project_groups one group at a time in scalar additions: the group's LANES
 * sums in LANES variables (independent chains of additions), one load and
 * one addition a pixel, the same additions in the same order. On AMD's Zen 3
 * it beats both AVX2 loops, whose inserts (or gathers) of eight pixels into
 * a vector bound them: 0.54 against 0.62 ms a frame of the benchmark model
 * for the loads, 0.81 for project_groups (paired, load 1.4). GCC's SLP
 * vectoriser would pack the eight additions into SSE with shuffles, as slow
 * as the loads: not here. Two steps a turn of the loop. */
#if defined(__GNUC__) && !defined(__clang__)
#define SKD_NO_SLP __attribute__((optimize("no-tree-slp-vectorize")))
#else
#define SKD_NO_SLP
#endif

/* The 16-bit index at bit `at` (16 or 32) of a step's word: a shift and a
 * mask, or BMI1's bextr (one instruction: on Zen 3 the shifts, masks and
 * copies of the plain loop bound it with the loads; a half of the benchmark
 * model's members 0.264 -> 0.230 ms, with the two steps a turn). */
#define FIELD_SHIFT(word, at) ((word) >> (at) & 0xffff)
#define FIELD_BEXTR(word, at) _bextr_u64((word), (at), 16)

#if defined(SKD_STEP_WORDS)
#define SCALAR_STEP(step, FIELD)                                                                \
    do {                                                                                        \
        uint64_t lo, hi;                                                                        \
        memcpy(&lo, (step), sizeof lo);                                                         \
        memcpy(&hi, (step) + 4, sizeof hi);                                                     \
        a0 += x[(uint16_t)lo];                                                                  \
        a1 += x[FIELD(lo, 16)];                                                                 \
        a2 += x[FIELD(lo, 32)];                                                                 \
        a3 += x[lo >> 48];                                                                      \
        a4 += x[(uint16_t)hi];                                                                  \
        a5 += x[FIELD(hi, 16)];                                                                 \
        a6 += x[FIELD(hi, 32)];                                                                 \
        a7 += x[hi >> 48];                                                                      \
    } while (0)
#else
#define SCALAR_STEP(step, FIELD)                                                                \
    do {                                                                                        \
        const uint16_t *s_ = (step);                                                            \
        a0 += x[s_[0]];                                                                         \
        a1 += x[s_[1]];                                                                         \
        a2 += x[s_[2]];                                                                         \
        a3 += x[s_[3]];                                                                         \
        a4 += x[s_[4]];                                                                         \
        a5 += x[s_[5]];                                                                         \
        a6 += x[s_[6]];                                                                         \
        a7 += x[s_[7]];                                                                         \
    } while (0)
#endif

#define DEFINE_PROJECT_SCALAR(NAME, TARGET, FIELD)                                              \
    SKD_NO_SLP TARGET static Py_ssize_t NAME(const float *restrict x,                           \
                                             const uint16_t *restrict lanes, Py_ssize_t c,      \
                                             Py_ssize_t n_groups, float *restrict f)            \
    {                                                                                           \
        for (Py_ssize_t g = 0; g < n_groups; g++) {                                             \
            const uint16_t *ix = lanes + g * c * LANES;                                         \
            float a0 = 0.0f, a1 = 0.0f, a2 = 0.0f, a3 = 0.0f, a4 = 0.0f, a5 = 0.0f,             \
                  a6 = 0.0f, a7 = 0.0f;                                                         \
            Py_ssize_t j = 0;                                                                   \
            for (; j + 2 <= c; j += 2) {                                                        \
                SCALAR_STEP(ix + j * LANES, FIELD);                                             \
                SCALAR_STEP(ix + (j + 1) * LANES, FIELD);                                       \
            }                                                                                   \
            if (j < c) {                                                                        \
                SCALAR_STEP(ix + j * LANES, FIELD);                                             \
            }                                                                                   \
            float *o = f + g * LANES;                                                           \
            o[0] = a0;                                                                          \
            o[1] = a1;                                                                          \
            o[2] = a2;                                                                          \
            o[3] = a3;                                                                          \
            o[4] = a4;                                                                          \
            o[5] = a5;                                                                          \
            o[6] = a6;                                                                          \
            o[7] = a7;                                                                          \
        }                                                                                       \
        return n_groups;                                                                        \
    }

DEFINE_PROJECT_SCALAR(project_groups_scalar, , FIELD_SHIFT)
#if defined(SKD_X86) && defined(SKD_STEP_WORDS)
DEFINE_PROJECT_SCALAR(project_groups_bextr, __attribute__((target("bmi"))), FIELD_BEXTR)
#define SKD_BEXTR 1
#endif

/* The frame loop this CPU runs: AVX2 gathers where the CPU has AVX2 (on the
 * Xeon they beat the portable loop, 0.45 against 0.55 ms a frame; see
 * GROUPS), but on AMD's the scalar loop (Zen 3: 1.16 times faster than the
 * pixels loaded one by one into vectors, which were 1.77 times faster than
 * the gathers, 1.37 times than the portable loop, a frame of the benchmark
 * model, paired), the portable loop elsewhere. */
static int frame_path(void)
{
#if defined(SKD_X86)
    if (__builtin_cpu_supports("avx2")) {
        if (!__builtin_cpu_is("amd")) {
            return FRAME_GATHERS;
        }
#if defined(SKD_BEXTR)
        if (__builtin_cpu_supports("bmi")) {
            return FRAME_BEXTR;
        }
#endif
        return FRAME_SCALAR;
    }
#endif
    return FRAME_PORTABLE;
}

/* F[s, g * LANES + l] = sum_j X[s, lanes[g, j, l]]; `path` one of the above
 * (a path that needs AVX2 runs the portable loop on a CPU without it) */
static void project_one(const float *restrict X, Py_ssize_t n_samples, Py_ssize_t n_features,
                        const uint16_t *restrict lanes, Py_ssize_t c, Py_ssize_t n_groups,
                        int path, float *restrict F)
{
    path = path == FRAME_AUTO ? frame_path() : path;
#if defined(SKD_X86)
    if ((path == FRAME_GATHERS || path == FRAME_LOADS) && !__builtin_cpu_supports("avx2")) {
        path = FRAME_PORTABLE;
    }
#endif
#if defined(SKD_BEXTR)
    if (path == FRAME_BEXTR && !__builtin_cpu_supports("bmi")) {
        path = FRAME_SCALAR;
    }
#else
    if (path == FRAME_BEXTR) {
        path = FRAME_SCALAR;
    }
#endif
    for (Py_ssize_t s = 0; s < n_samples; s++) {
        const float *x = X + s * n_features;
        float *f = F + s * n_groups * LANES;
        Py_ssize_t done = 0;
#if defined(SKD_X86)
        if (path == FRAME_GATHERS) {
            done = project_groups_avx2(x, lanes, c, n_groups, f);
        } else if (path == FRAME_LOADS) {
            done = project_groups_loads(x, lanes, c, n_groups, f);
        }
#endif
        if (path == FRAME_SCALAR) {
            done = project_groups_scalar(x, lanes, c, n_groups, f);
        }
#if defined(SKD_BEXTR)
        if (path == FRAME_BEXTR) {
            done = project_groups_bextr(x, lanes, c, n_groups, f);
        }
#endif
        project_groups(x, lanes, c, done, n_groups, f);
    }
}

/* GCC's -O3 unroll-and-jam fuses two neighbouring rows of a loop nest like
 * project_many's into one scalar loop that it then does not vectorise (3x
 * slower); this keeps the nest as written. */
#if defined(__GNUC__) && !defined(__clang__)
#define SKD_NO_JAM __attribute__((optimize("no-loop-unroll-and-jam")))
#else
#define SKD_NO_JAM
#endif

/* Samples whose sums the batch projection keeps in vector registers at once;
 * the caller pads the transposed pixels to a multiple of it. */
#define SAMPLE_BLOCK 64

/* F[s, i] = sum_j XT[pixel_j(i), s]: the same sums, vectorised over a block of
 * SAMPLE_BLOCK samples whose partial sums stay in registers while the
 * neuron's pixel rows stream past; XT rows are `stride` floats (n_samples
 * rounded up to SAMPLE_BLOCK, the padding summed and never written out). */
SKD_CLONES_512 SKD_NO_JAM
static void project_many(const float *XT, Py_ssize_t n_samples, Py_ssize_t stride,
                         const uint16_t *lanes, Py_ssize_t c, Py_ssize_t n_groups, float *F)
{
    Py_ssize_t width = n_groups * LANES;
    for (Py_ssize_t g = 0; g < n_groups; g++) {
        for (int l = 0; l < LANES; l++) {
            const uint16_t *ix = lanes + g * c * LANES + l;
            float *f = F + g * LANES + l;
            for (Py_ssize_t s0 = 0; s0 < n_samples; s0 += SAMPLE_BLOCK) {
                float acc[SAMPLE_BLOCK] = {0.0f};
                for (Py_ssize_t j = 0; j < c; j++) {
                    const float *row = XT + (Py_ssize_t)ix[j * LANES] * stride + s0;
                    for (int k = 0; k < SAMPLE_BLOCK; k++) {
                        acc[k] += row[k];
                    }
                }
                Py_ssize_t n = n_samples - s0 < SAMPLE_BLOCK ? n_samples - s0 : SAMPLE_BLOCK;
                for (Py_ssize_t k = 0; k < n; k++) {
                    f[(s0 + k) * width] = acc[k];
                }
            }
        }
    }
}

/* The batch projection in tiles that stay in L1 (project_tiles): TILE_SAMPLES
 * samples of PIXEL_BLOCK pixels, 32 KB. */
#define TILE_SAMPLES 32
#define PIXEL_BLOCK 256

/* project_many's sums with the pixels read from L1. XT comes in tiles of
 * TILE_SAMPLES samples, (n_tiles, n_features + 1, TILE_SAMPLES) floats, the
 * last pixel row of each tile zeros. For each tile the pixels are taken in
 * blocks of PIXEL_BLOCK; a group's LANES neurons add their pixels of the
 * block side by side (LANES * TILE_SAMPLES / 16 independent vector sums).
 * `steps` holds, block after block and in each block group after group, a
 * group's pixels in the block: step t is the t-th pixel of each of its
 * LANES neurons in the block (LANES uint16), or the zero row (n_features)
 * where a neuron has fewer: x + 0.0f is x (a sum started at 0.0f is never
 * -0.0f), so each neuron adds its pixels in their order from 0.0f, as
 * project_many does, where its indices ascend (the caller's condition).
 * The steps of block b and group g are [offsets[b * n_groups + g],
 * offsets[b * n_groups + g + 1]) (in units of LANES indices); the pixels of
 * `steps` are below n_features + 1 (the caller's layout). Groups g0 to g1 - 1
 * are computed, F[s, (g - g0) * LANES + l]; their partial sums wait in `part`
 * ((g1 - g0) * LANES * TILE_SAMPLES floats) from block to block. */
/* F's rows s0.. of a tile from its partial sums `part` (width neurons x
 * TILE_SAMPLES), 16 neurons at a time (their sums, 2 KB, stay in L1 while
 * the samples' rows are written) */
SKD_INLINE void tile_rows_out(const float *restrict part, Py_ssize_t n_samples, Py_ssize_t s0,
                              Py_ssize_t width, float *restrict F)
{
    Py_ssize_t n = n_samples - s0 < TILE_SAMPLES ? n_samples - s0 : TILE_SAMPLES;
    for (Py_ssize_t i0 = 0; i0 < width; i0 += 16) {
        Py_ssize_t i1 = i0 + 16 < width ? i0 + 16 : width;
        for (Py_ssize_t k = 0; k < n; k++) {
            float *f = F + (s0 + k) * width;
            for (Py_ssize_t i = i0; i < i1; i++) {
                f[i] = part[i * TILE_SAMPLES + k];
            }
        }
    }
}

/* The steps [lo, hi) of block b and group g, clamped: a damaged layout reads
 * nothing outside `steps` */
SKD_INLINE void tile_steps(const int64_t *offsets, Py_ssize_t b, Py_ssize_t n_groups,
                           Py_ssize_t g, Py_ssize_t n_steps, Py_ssize_t *lo, Py_ssize_t *hi)
{
    Py_ssize_t a = offsets[b * n_groups + g], z = offsets[b * n_groups + g + 1];
    a = a < 0 ? 0 : a < n_steps ? a : n_steps;
    *lo = a;
    *hi = z < a ? a : z < n_steps ? z : n_steps;
}

SKD_CLONES_512 SKD_NO_JAM
static void project_tiles(const float *restrict XT, Py_ssize_t n_samples, Py_ssize_t n_features,
                          const uint16_t *restrict steps, Py_ssize_t n_steps,
                          const int64_t *restrict offsets, Py_ssize_t n_groups, Py_ssize_t g0,
                          Py_ssize_t g1, Py_ssize_t n_blocks, float *restrict part,
                          float *restrict F)
{
    Py_ssize_t width = (g1 - g0) * LANES, rows = n_features + 1;
    for (Py_ssize_t s0 = 0; s0 < n_samples; s0 += TILE_SAMPLES) {
        const float *tile = XT + (s0 / TILE_SAMPLES) * rows * TILE_SAMPLES;
        for (Py_ssize_t b = 0; b < n_blocks; b++) {
            for (Py_ssize_t g = g0; g < g1; g++) {
                Py_ssize_t lo, hi;
                tile_steps(offsets, b, n_groups, g, n_steps, &lo, &hi);
                float acc[LANES][TILE_SAMPLES];
                float *sums = part + (g - g0) * LANES * TILE_SAMPLES;
                for (int l = 0; l < LANES; l++) {
                    for (int k = 0; k < TILE_SAMPLES; k++) {
                        acc[l][k] = b ? sums[l * TILE_SAMPLES + k] : 0.0f;
                    }
                }
                for (Py_ssize_t t = lo; t < hi; t++) {
                    const uint16_t *ix = steps + t * LANES;
                    for (int l = 0; l < LANES; l++) {
                        const float *row = tile + (Py_ssize_t)ix[l] * TILE_SAMPLES;
                        for (int k = 0; k < TILE_SAMPLES; k++) {
                            acc[l][k] += row[k];
                        }
                    }
                }
                for (int l = 0; l < LANES; l++) {
                    for (int k = 0; k < TILE_SAMPLES; k++) {
                        sums[l * TILE_SAMPLES + k] = acc[l][k];
                    }
                }
            }
        }
        tile_rows_out(part, n_samples, s0, width, F);
    }
}

#if defined(SKD_X86)
/* acc[l][v] += the pixel rows of the steps [lo, hi) of 4 neurons: step t's 4
 * pixels are steps[t * stride + l] (uint16, read as one 64-bit word), each
 * row TILE_SAMPLES floats of the tile, 4 x TILE_SAMPLES / 8 sums in
 * registers */
__attribute__((target("avx2"))) SKD_INLINE void add_steps4(const float *restrict tile,
                                                         const uint16_t *restrict steps,
                                                         Py_ssize_t stride, Py_ssize_t lo,
                                                         Py_ssize_t hi,
                                                         __m256 acc[4][TILE_SAMPLES / 8])
{
    for (Py_ssize_t t = lo; t < hi; t++) {
        uint64_t word;
        memcpy(&word, steps + t * stride, sizeof word);
        for (int l = 0; l < 4; l++) {
            const float *row = tile + (Py_ssize_t)(word >> (16 * l) & 0xffff) * TILE_SAMPLES;
            for (int v = 0; v < TILE_SAMPLES / 8; v++) {
                acc[l][v] = _mm256_add_ps(acc[l][v], _mm256_loadu_ps(row + 8 * v));
            }
        }
    }
}

/* project_tiles with AVX2 intrinsics for CPUs with 16 vector registers: a
 * group's sums are 8 lanes x 32 samples, 32 vectors, which the compiled loop
 * above keeps in memory there (a load and a store beside each addition);
 * here half the group's lanes at a time, 4 x 32 sums in 16 registers, each
 * addition taking its pixels from L1. The same additions in the same order
 * (each neuron's pixels of a block in their steps' order, blocks in order). */
__attribute__((target("avx2")))
static void project_tiles_avx2(const float *restrict XT, Py_ssize_t n_samples,
                               Py_ssize_t n_features, const uint16_t *restrict steps,
                               Py_ssize_t n_steps, const int64_t *restrict offsets,
                               Py_ssize_t n_groups, Py_ssize_t g0, Py_ssize_t g1,
                               Py_ssize_t n_blocks, float *restrict part, float *restrict F)
{
    enum { HALF = LANES / 2, VECTORS = TILE_SAMPLES / 8 };
    Py_ssize_t width = (g1 - g0) * LANES, rows = n_features + 1;
    for (Py_ssize_t s0 = 0; s0 < n_samples; s0 += TILE_SAMPLES) {
        const float *tile = XT + (s0 / TILE_SAMPLES) * rows * TILE_SAMPLES;
        for (Py_ssize_t b = 0; b < n_blocks; b++) {
            for (Py_ssize_t g = g0; g < g1; g++) {
                Py_ssize_t lo, hi;
                tile_steps(offsets, b, n_groups, g, n_steps, &lo, &hi);
                for (int h = 0; h < LANES; h += HALF) {
                    float *sums = part + ((g - g0) * LANES + h) * TILE_SAMPLES;
                    __m256 acc[HALF][VECTORS];
                    for (int l = 0; l < HALF; l++) {
                        for (int v = 0; v < VECTORS; v++) {
                            acc[l][v] = b ? _mm256_loadu_ps(sums + l * TILE_SAMPLES + 8 * v)
                                          : _mm256_setzero_ps();
                        }
                    }
                    add_steps4(tile, steps + h, LANES, lo, hi, acc);
                    for (int l = 0; l < HALF; l++) {
                        for (int v = 0; v < VECTORS; v++) {
                            _mm256_storeu_ps(sums + l * TILE_SAMPLES + 8 * v, acc[l][v]);
                        }
                    }
                }
            }
        }
        tile_rows_out(part, n_samples, s0, width, F);
    }
}
#endif

#if defined(SKD_X86)
/* Whether project_tiles runs its AVX2 twin here: AVX2 without AVX-512 */
static int tiles_avx2(void)
{
    return __builtin_cpu_supports("avx2") && !__builtin_cpu_supports("avx512f");
}
#endif

/* The layout of project_tiles from the lanes (indices ascending in each
 * neuron): with `steps` NULL, offsets[b * n_groups + g + 1] - offsets[b *
 * n_groups + g] = the most pixels a neuron of group g has in block b
 * (offsets[0] = 0, the rest cumulative); else steps filled from the offsets
 * (n_features where a neuron has fewer pixels than its group's most). */
static void tile_layout(const uint16_t *lanes, Py_ssize_t c, Py_ssize_t n_groups,
                        Py_ssize_t n_neurons, Py_ssize_t n_features, int64_t *offsets,
                        uint16_t *steps, Py_ssize_t n_steps)
{
    Py_ssize_t n_blocks = (n_features + PIXEL_BLOCK - 1) / PIXEL_BLOCK;
    if (steps == NULL) {
        memset(offsets, 0, sizeof(int64_t) * (size_t)(n_blocks * n_groups + 1));
    } else {
        for (Py_ssize_t i = 0; i < n_steps * LANES; i++) {
            steps[i] = (uint16_t)n_features;
        }
    }
    for (Py_ssize_t g = 0; g < n_groups; g++) {
        /* the padding neurons of the last group (not ascending) add the zero row */
        for (int l = 0; l < LANES && g * LANES + l < n_neurons; l++) {
            const uint16_t *ix = lanes + g * c * LANES + l;
            Py_ssize_t b = -1, t = 0;
            for (Py_ssize_t j = 0; j < c; j++) {
                Py_ssize_t block = ix[j * LANES] / PIXEL_BLOCK;
                t = block == b ? t + 1 : 0; /* the t-th pixel of the block */
                b = block;
                int64_t *o = offsets + b * n_groups + g;
                if (steps == NULL) {
                    o[1] = o[1] > t + 1 ? o[1] : t + 1;
                } else if (o[0] + t < o[1] && o[1] <= n_steps) {
                    steps[(o[0] + t) * LANES + l] = ix[j * LANES];
                }
            }
        }
    }
    if (steps == NULL) {
        for (Py_ssize_t k = 0; k < n_blocks * n_groups; k++) {
            offsets[k + 1] += offsets[k];
        }
    }
}

/* Whether project_quads runs here by default: CPUs with AVX2 but not
 * AVX-512 (project_tiles' 32 registers hold a whole group there) */
static int has_quads(void)
{
#if defined(SKD_X86)
    return tiles_avx2();
#else
    return 0;
#endif
}

/* ---- The batch projection in sorted quads (project_quads) ----
 *
 * project_tiles runs the LANES neurons of a group side by side, so that each
 * group takes, in each block of pixels, as many steps as its neuron with the
 * most pixels there: on the benchmark model (neurons of 205 of 2048 pixels)
 * a quarter of its additions add the zero row. project_quads runs 4 neurons
 * at a time (4 x TILE_SAMPLES sums, 16 AVX2 registers), chosen per block of
 * QUAD_BLOCK pixels: the neurons of each window of QUAD_WINDOW, sorted by
 * their number of pixels in the block (the most first, then by index), make
 * the quads, which then take nearly no padding steps (benchmark model: 2.54
 * million additions of a pixel row a tile against project_tiles' 3.16
 * million). Measured there (AMD EPYC, Zen 3, 128 rows, ms a row, medians):
 * blocks of 128 pixels 0.131 (a quad's sums loaded and stored twice as
 * often), 256 0.118, 512 0.140 (a block no longer fits L1), project_tiles
 * 0.141; benchmarks/bench_kernel_paths.py. Each
 * neuron's additions are those of project_tiles: its pixels of a block in
 * ascending order, the blocks in order, from 0 (a padding step adds the zero
 * row, +0, which leaves a sum that started at +0 as it is).
 *
 * Layout (quad_layout): for block b and quad q (n_quads = n_groups * LANES / 4
 * quads a block, in windows), neurons[(b * n_quads + q) * 4 + i] is its i-th
 * neuron (an index into F's row) and its steps are [offsets[b * n_quads + q],
 * offsets[b * n_quads + q + 1]), 4 pixels a step (the zero row n_features
 * where a neuron has fewer pixels than the quad's first). */
#define QUAD 4
#ifndef QUAD_BLOCK
#define QUAD_BLOCK 256
#endif
#ifndef QUAD_WINDOW
#define QUAD_WINDOW 256
#endif

/* neurons' order in a quad window: the most pixels first, then by index */
typedef struct {
    int32_t count, neuron;
} QuadKey;

static int quad_key_order(const void *a, const void *b)
{
    const QuadKey *x = a, *y = b;
    if (x->count != y->count) {
        return x->count > y->count ? -1 : 1;
    }
    return x->neuron < y->neuron ? -1 : x->neuron > y->neuron;
}

/* first[n * (n_blocks + 1) + b]: the index of neuron n's first pixel in block
 * b or later (its pixels ascend), for b <= n_blocks; padding neurons (from
 * n_neurons) have none */
static void quad_firsts(const uint16_t *lanes, Py_ssize_t c, Py_ssize_t n_groups,
                        Py_ssize_t n_neurons, Py_ssize_t n_blocks, int32_t *first)
{
    for (Py_ssize_t n = 0; n < n_groups * LANES; n++) {
        int32_t *f = first + n * (n_blocks + 1);
        const uint16_t *ix = lanes + (n / LANES) * c * LANES + n % LANES;
        Py_ssize_t j = 0;
        for (Py_ssize_t b = 0; b <= n_blocks; b++) {
            while (n < n_neurons && j < c && ix[j * LANES] < b * QUAD_BLOCK) {
                j++;
            }
            f[b] = (int32_t)(n < n_neurons ? j : 0);
        }
    }
}

/* quad_layout: with `steps` NULL, the neurons and the offsets (offsets[0] =
 * 0, cumulative); else the steps too, from them. `first` and `keys` are
 * scratch ((n_blocks + 1) ints per neuron, QUAD_WINDOW keys). */
static void quad_layout(const uint16_t *lanes, Py_ssize_t c, Py_ssize_t n_groups,
                        Py_ssize_t n_neurons, Py_ssize_t n_features, int64_t *offsets,
                        int32_t *neurons, uint16_t *steps, Py_ssize_t n_steps, int32_t *first,
                        QuadKey *keys)
{
    Py_ssize_t n_blocks = (n_features + QUAD_BLOCK - 1) / QUAD_BLOCK;
    Py_ssize_t width = n_groups * LANES, n_quads = width / QUAD;
    quad_firsts(lanes, c, n_groups, n_neurons, n_blocks, first);
    offsets[0] = 0;
    for (Py_ssize_t b = 0; b < n_blocks; b++) {
        for (Py_ssize_t w0 = 0; w0 < width; w0 += QUAD_WINDOW) {
            Py_ssize_t w1 = w0 + QUAD_WINDOW < width ? w0 + QUAD_WINDOW : width;
            for (Py_ssize_t n = w0; n < w1; n++) {
                const int32_t *f = first + n * (n_blocks + 1);
                keys[n - w0].count = f[b + 1] - f[b];
                keys[n - w0].neuron = (int32_t)n;
            }
            qsort(keys, (size_t)(w1 - w0), sizeof *keys, quad_key_order);
            for (Py_ssize_t i = 0; i < w1 - w0; i += QUAD) {
                Py_ssize_t q = b * n_quads + (w0 + i) / QUAD;
                for (int l = 0; l < QUAD; l++) {
                    neurons[q * QUAD + l] = keys[i + l].neuron;
                }
                offsets[q + 1] = offsets[q] + keys[i].count;
                if (steps == NULL || offsets[q + 1] > n_steps) {
                    continue;
                }
                for (int l = 0; l < QUAD; l++) {
                    Py_ssize_t n = keys[i + l].neuron;
                    const int32_t *f = first + n * (n_blocks + 1);
                    const uint16_t *ix = lanes + (n / LANES) * c * LANES + n % LANES;
                    for (Py_ssize_t t = 0; t < keys[i].count; t++) {
                        Py_ssize_t j = f[b] + t;
                        steps[(offsets[q] + t) * QUAD + l] =
                            j < f[b + 1] ? ix[j * LANES] : (uint16_t)n_features;
                    }
                }
            }
        }
    }
}

/* The steps [lo, hi) of quad q of block b, clamped to the steps, and its 4
 * neurons, 0 where one is outside F's row (a damaged layout then reads and
 * writes nothing outside the buffers) */
SKD_INLINE void quad_steps(const int64_t *offsets, const int32_t *neurons, Py_ssize_t q,
                           Py_ssize_t n_steps, Py_ssize_t width, Py_ssize_t *lo, Py_ssize_t *hi,
                           Py_ssize_t nq[QUAD])
{
    Py_ssize_t a = offsets[q], z = offsets[q + 1];
    a = a < 0 ? 0 : a < n_steps ? a : n_steps;
    *lo = a;
    *hi = z < a ? a : z < n_steps ? z : n_steps;
    for (int l = 0; l < QUAD; l++) {
        Py_ssize_t n = neurons[q * QUAD + l];
        nq[l] = 0 <= n && n < width ? n : 0;
    }
}

/* F[s, n] for every neuron n of the layout (width = n_quads * QUAD): the
 * portable loop */
static void project_quads(const float *restrict XT, Py_ssize_t n_samples, Py_ssize_t n_features,
                          const uint16_t *restrict steps, Py_ssize_t n_steps,
                          const int64_t *restrict offsets, const int32_t *restrict neurons,
                          Py_ssize_t n_quads, float *restrict part, float *restrict F)
{
    Py_ssize_t width = n_quads * QUAD, rows = n_features + 1;
    Py_ssize_t n_blocks = (n_features + QUAD_BLOCK - 1) / QUAD_BLOCK;
    for (Py_ssize_t s0 = 0; s0 < n_samples; s0 += TILE_SAMPLES) {
        const float *tile = XT + (s0 / TILE_SAMPLES) * rows * TILE_SAMPLES;
        for (Py_ssize_t b = 0; b < n_blocks; b++) {
            for (Py_ssize_t q = b * n_quads; q < (b + 1) * n_quads; q++) {
                Py_ssize_t lo, hi, nq[QUAD];
                quad_steps(offsets, neurons, q, n_steps, width, &lo, &hi, nq);
                for (int l = 0; l < QUAD; l++) {
                    float *sums = part + nq[l] * TILE_SAMPLES;
                    float acc[TILE_SAMPLES];
                    for (int k = 0; k < TILE_SAMPLES; k++) {
                        acc[k] = b ? sums[k] : 0.0f;
                    }
                    for (Py_ssize_t t = lo; t < hi; t++) {
                        const float *row = tile + (Py_ssize_t)steps[t * QUAD + l] * TILE_SAMPLES;
                        for (int k = 0; k < TILE_SAMPLES; k++) {
                            acc[k] += row[k];
                        }
                    }
                    for (int k = 0; k < TILE_SAMPLES; k++) {
                        sums[k] = acc[k];
                    }
                }
            }
        }
        tile_rows_out(part, n_samples, s0, width, F);
    }
}

#if defined(SKD_X86)
/* project_quads with AVX2: a quad's 4 x 32 sums in 16 registers; the
 * windows' quads one window after another, its blocks in order, so that the
 * window's partial sums (QUAD_WINDOW x TILE_SAMPLES floats, 32 KB) stay in
 * L1 and L2 while its blocks of pixels come from L2 (block after block over
 * all the neurons, the partial sums of all, 1.5 MB on the benchmark model,
 * went to L3 and back every block: about 3% slower) */
__attribute__((target("avx2")))
static void project_quads_avx2(const float *restrict XT, Py_ssize_t n_samples,
                               Py_ssize_t n_features, const uint16_t *restrict steps,
                               Py_ssize_t n_steps, const int64_t *restrict offsets,
                               const int32_t *restrict neurons, Py_ssize_t n_quads,
                               float *restrict part, float *restrict F)
{
    enum { VECTORS = TILE_SAMPLES / 8, WINDOW_QUADS = QUAD_WINDOW / QUAD };
    Py_ssize_t width = n_quads * QUAD, rows = n_features + 1;
    Py_ssize_t n_blocks = (n_features + QUAD_BLOCK - 1) / QUAD_BLOCK;
    for (Py_ssize_t s0 = 0; s0 < n_samples; s0 += TILE_SAMPLES) {
        const float *tile = XT + (s0 / TILE_SAMPLES) * rows * TILE_SAMPLES;
        for (Py_ssize_t w0 = 0; w0 < n_quads; w0 += WINDOW_QUADS) {
        Py_ssize_t w1 = w0 + WINDOW_QUADS < n_quads ? w0 + WINDOW_QUADS : n_quads;
        for (Py_ssize_t b = 0; b < n_blocks; b++) {
            for (Py_ssize_t q = b * n_quads + w0; q < b * n_quads + w1; q++) {
                Py_ssize_t lo, hi, nq[QUAD];
                quad_steps(offsets, neurons, q, n_steps, width, &lo, &hi, nq);
                __m256 acc[QUAD][VECTORS];
                for (int l = 0; l < QUAD; l++) {
                    for (int v = 0; v < VECTORS; v++) {
                        acc[l][v] = b ? _mm256_loadu_ps(part + nq[l] * TILE_SAMPLES + 8 * v)
                                      : _mm256_setzero_ps();
                    }
                }
                add_steps4(tile, steps, QUAD, lo, hi, acc);
                for (int l = 0; l < QUAD; l++) {
                    for (int v = 0; v < VECTORS; v++) {
                        _mm256_storeu_ps(part + nq[l] * TILE_SAMPLES + 8 * v, acc[l][v]);
                    }
                }
            }
        }
        }
        tile_rows_out(part, n_samples, s0, width, F);
    }
}
#endif

/* Classes whose sums one call of a block function keeps in registers: WIDE
 * blocks while they fill the row, then NARROW ones; rows of W are padded to a
 * multiple of NARROW bytes (the padding is never written out). */
#define WIDE 256
#define NARROW 64

/* o[k] = (float)(sum_i W[offsets[i] + k]) * scale + bias[k] for k < n_out: WIDTH
 * sums of type ACC, which the compiler keeps in vector registers while the
 * n selected rows stream past. */
#define DEFINE_BLOCK_SUMS(NAME, ACC, WIDTH)                                                     \
    SKD_INLINE void NAME(const int8_t *restrict W, const Py_ssize_t *restrict offsets,          \
                         Py_ssize_t n, float scale, const float *restrict bias, Py_ssize_t n_out, \
                         float *restrict o)                                                     \
    {                                                                                           \
        ACC acc[WIDTH] = {0};                                                                   \
        for (Py_ssize_t i = 0; i < n; i++) {                                                    \
            const int8_t *row = W + offsets[i];                                                 \
            ACC w[WIDTH];                                                                       \
            for (int k = 0; k < WIDTH; k++) {                                                   \
                w[k] = row[k];                                                                  \
            }                                                                                   \
            for (int k = 0; k < WIDTH; k++) {                                                   \
                acc[k] = (ACC)(acc[k] + w[k]);                                                  \
            }                                                                                   \
        }                                                                                       \
        for (Py_ssize_t k = 0; k < n_out; k++) {                                                \
            float scaled = (float)acc[k] * scale;                                               \
            o[k] = scaled + bias[k];                                                            \
        }                                                                                       \
    }

DEFINE_BLOCK_SUMS(wide16, int16_t, WIDE)
DEFINE_BLOCK_SUMS(narrow16, int16_t, NARROW)
DEFINE_BLOCK_SUMS(wide32, int32_t, WIDE / 2)
DEFINE_BLOCK_SUMS(narrow32, int32_t, NARROW)

/* out[m, s, k] = (sum over j with codes[s, m, j] != 0 of W[m, j, k]) * scale[m]
 * + bias[m, k]; W's rows are `stride` bytes (a multiple of NARROW). `offsets`
 * (n_samples * n_neurons) and `counts` (n_samples) are scratch: the selected
 * rows of one member for every sample, so that each block of classes of the
 * member's weights is read for all samples while it is in cache. */
#define DEFINE_LOGITS(NAME, WIDE_SUMS, NARROW_SUMS, WIDE_WIDTH)                                 \
    SKD_CLONES_512                                                                              \
    static void NAME(const int8_t *W, Py_ssize_t n_members, Py_ssize_t n_neurons,               \
                     Py_ssize_t n_classes, Py_ssize_t stride, const uint8_t *codes,             \
                     Py_ssize_t n_samples, const float *scale, const float *bias,              \
                     Py_ssize_t *offsets, Py_ssize_t *counts, float *out)                       \
    {                                                                                           \
        for (Py_ssize_t m = 0; m < n_members; m++) {                                            \
            const int8_t *Wm = W + m * n_neurons * stride;                                      \
            for (Py_ssize_t s = 0; s < n_samples; s++) {                                        \
                const uint8_t *code = codes + (s * n_members + m) * n_neurons;                  \
                Py_ssize_t *rows = offsets + s * n_neurons, n = 0;                              \
                for (Py_ssize_t j = 0; j < n_neurons; j++) {                                    \
                    rows[n] = j * stride;                                                       \
                    n += code[j] != 0;                                                          \
                }                                                                               \
                counts[s] = n;                                                                  \
            }                                                                                   \
            const float *bm = bias + m * n_classes;                                             \
            /* WIDE blocks while the padded row holds one, then NARROW ones */                  \
            for (Py_ssize_t k0 = 0; k0 < n_classes;) {                                          \
                int wide = k0 + WIDE_WIDTH <= stride;                                           \
                Py_ssize_t width = wide ? WIDE_WIDTH : NARROW;                                  \
                Py_ssize_t n_out = n_classes - k0 < width ? n_classes - k0 : width;             \
                for (Py_ssize_t s = 0; s < n_samples; s++) {                                    \
                    const Py_ssize_t *rows = offsets + s * n_neurons;                           \
                    float *o = out + (m * n_samples + s) * n_classes + k0;                      \
                    if (wide) {                                                                 \
                        WIDE_SUMS(Wm + k0, rows, counts[s], scale[m], bm + k0, n_out, o);       \
                    } else {                                                                    \
                        NARROW_SUMS(Wm + k0, rows, counts[s], scale[m], bm + k0, n_out, o);     \
                    }                                                                           \
                }                                                                               \
                k0 += width;                                                                    \
            }                                                                                   \
        }                                                                                       \
    }

DEFINE_LOGITS(logits16, wide16, narrow16, WIDE)
DEFINE_LOGITS(logits32, wide32, narrow32, WIDE / 2)

/* ---- The logits of a few codes, each selected row read whole ----
 *
 * For one code, logits16's blocks read 256 bytes of each selected row, then
 * the next 256 of each, and so on: pieces at irregular strides that the
 * hardware prefetcher does not foresee, so that one frame of the benchmark
 * model (6.3 MB of selected rows) waits on memory (AMD EPYC, Zen 3: 0.9-1.2
 * ms, about 6 GB/s, where a plain stream of the same bytes takes 0.19 ms).
 * logits_stream reads each selected row whole, STREAM_ROWS rows added at a
 * time into int16 sums of all the classes (in L1), and prefetches the rows
 * STREAM_AHEAD rows ahead (the next member's too): measured on that machine,
 * the 64 x 96 rows of 1000 classes in 0.20 ms (1 row at a time 0.32, 4 rows
 * 0.22; without the prefetches 0.41 / 0.25 / 0.23). The same exact integer
 * sums as logits16 (int16: the caller makes sure no sum can overflow), the
 * same scaling. */
#define STREAM_ROWS 8
#define STREAM_AHEAD 16

#if defined(__GNUC__)
#define SKD_PREFETCH(p) __builtin_prefetch((p), 0, 3)
#else
#define SKD_PREFETCH(p) ((void)(p))
#endif

/* acc[k] += r[0][k] + ... + r[STREAM_ROWS - 1][k] for k < width (a multiple
 * of 32), in int16 */
static void add_rows_portable(const int8_t *const *r, Py_ssize_t width, int16_t *restrict acc)
{
    for (Py_ssize_t k = 0; k < width; k++) {
        int16_t sum = 0;
        for (int q = 0; q < STREAM_ROWS; q++) {
            sum = (int16_t)(sum + r[q][k]);
        }
        acc[k] = (int16_t)(acc[k] + sum);
    }
}

#if defined(SKD_X86)
__attribute__((target("avx2"))) SKD_INLINE __m256i widened(const int8_t *row, Py_ssize_t k)
{
    return _mm256_cvtepi8_epi16(_mm_loadu_si128((const __m128i *)(row + k)));
}

/* add_rows_portable with AVX2: 16 classes a step, the rows summed pairwise */
__attribute__((target("avx2")))
static void add_rows_avx2(const int8_t *const *r, Py_ssize_t width, int16_t *restrict acc)
{
    for (Py_ssize_t k = 0; k < width; k += 16) {
        __m256i s01 = _mm256_add_epi16(widened(r[0], k), widened(r[1], k));
        __m256i s23 = _mm256_add_epi16(widened(r[2], k), widened(r[3], k));
        __m256i s45 = _mm256_add_epi16(widened(r[4], k), widened(r[5], k));
        __m256i s67 = _mm256_add_epi16(widened(r[6], k), widened(r[7], k));
        __m256i sum = _mm256_add_epi16(_mm256_add_epi16(s01, s23), _mm256_add_epi16(s45, s67));
        __m256i *a = (__m256i *)(acc + k);
        _mm256_storeu_si256(a, _mm256_add_epi16(_mm256_loadu_si256(a), sum));
    }
}
#endif

/* Pointers of the rows logits_stream adds, and where each member's start:
 * the rows of member m are rows[starts[m]] to rows[starts[m + 1] - 1],
 * padded with the zero row to a multiple of STREAM_ROWS, and STREAM_AHEAD
 * zero rows follow the last member's (the prefetches' targets). */
static void stream_rows(const int8_t *W, Py_ssize_t n_members, Py_ssize_t n_neurons,
                        Py_ssize_t stride, const uint8_t *code, const int8_t *zeros,
                        const int8_t **rows, Py_ssize_t *starts)
{
    Py_ssize_t n = 0;
    for (Py_ssize_t m = 0; m < n_members; m++) {
        starts[m] = n;
        const uint8_t *cm = code + m * n_neurons;
        for (Py_ssize_t j = 0; j < n_neurons; j++) {
            rows[n] = W + (m * n_neurons + j) * stride;
            n += cm[j] != 0;
        }
        while (n % STREAM_ROWS != 0) {
            rows[n++] = zeros;
        }
    }
    starts[n_members] = n;
    for (int i = 0; i < STREAM_AHEAD; i++) {
        rows[n + i] = zeros;
    }
}

/* The logits of `logits16` (the same arguments; at most 255 ones a code),
 * each code's selected rows read whole. `rows` (n_members * (n_neurons +
 * STREAM_ROWS) + STREAM_AHEAD pointers), `starts` (n_members + 1), `acc`
 * (stride int16) and `zeros` (stride zero bytes) are scratch; with
 * `portable`, the portable loop even where the CPU has AVX2 (the tests). */
static void logits_stream(const int8_t *W, Py_ssize_t n_members, Py_ssize_t n_neurons,
                          Py_ssize_t n_classes, Py_ssize_t stride, const uint8_t *codes,
                          Py_ssize_t n_samples, const float *scale, const float *bias,
                          int portable, const int8_t **rows, Py_ssize_t *starts,
                          int16_t *acc, const int8_t *zeros, float *out)
{
    Py_ssize_t width = (n_classes + 31) / 32 * 32; /* <= stride, a multiple of 64 */
    void (*add_rows)(const int8_t *const *, Py_ssize_t, int16_t *) = add_rows_portable;
#if defined(SKD_X86)
    if (!portable && __builtin_cpu_supports("avx2")) {
        add_rows = add_rows_avx2;
    }
#endif
    (void)portable;
    for (Py_ssize_t s = 0; s < n_samples; s++) {
        stream_rows(W, n_members, n_neurons, stride, codes + s * n_members * n_neurons, zeros,
                    rows, starts);
        for (Py_ssize_t m = 0; m < n_members; m++) {
            memset(acc, 0, (size_t)width * sizeof *acc);
            for (Py_ssize_t i = starts[m]; i < starts[m + 1]; i += STREAM_ROWS) {
                for (int q = 0; q < STREAM_ROWS; q++) {
                    const int8_t *ahead = rows[i + STREAM_AHEAD + q];
                    for (Py_ssize_t k = 0; k < width; k += 64) {
                        SKD_PREFETCH(ahead + k);
                    }
                }
                add_rows(rows + i, width, acc);
            }
            const float *bm = bias + m * n_classes;
            float *o = out + (m * n_samples + s) * n_classes;
            for (Py_ssize_t k = 0; k < n_classes; k++) {
                float scaled = (float)acc[k] * scale[m];
                o[k] = scaled + bm[k];
            }
        }
    }
}

/* Samples and vectors of 16 classes whose int32 sums the dot-product kernel
 * keeps in registers (16 of 32 AVX-512 registers); measured for 64 members of
 * 192 neurons and 1000 classes, 128 samples: 8 x 2 0.083 ms a sample, 4 x 4
 * 0.11, 16 x 1 0.096, the row sums of `logits` 0.175 (docs/results.rst). */
#define DOT_SAMPLES 8
#define DOT_VECTORS 2

#if defined(SKD_X86)
/* The logits of `logits` from dot products (AVX-512 VNNI): W packed as
 * Wp[m, j / 4, k, j % 4] (n4 = ceil(n_neurons / 4) quads of neurons, rows of
 * `stride` classes, a multiple of 16 * DOT_VECTORS), the codes as 0/1 bytes;
 * vpdpbusd adds code * weight over four neurons into int32 sums, all neurons
 * (the zeros of a code add nothing), DOT_SAMPLES samples at a time, whose
 * codes are first copied into `quads` (DOT_SAMPLES * n4 * 4 bytes), zero-padded.
 * The sums are exact integers, as the row sums'; the scaling is theirs
 * (one rounded multiplication, then one rounded addition). */
__attribute__((target("avx512f,avx512bw,avx512vnni")))
static void logits_dot(const int8_t *Wp, Py_ssize_t n_members, Py_ssize_t n_neurons,
                       Py_ssize_t n_classes, Py_ssize_t stride, const uint8_t *codes,
                       Py_ssize_t n_samples, const float *scale, const float *bias,
                       uint8_t *quads, float *out)
{
    Py_ssize_t n4 = (n_neurons + 3) / 4;
    for (Py_ssize_t m = 0; m < n_members; m++) {
        const int8_t *Wm = Wp + m * n4 * stride * 4;
        const float *bm = bias + m * n_classes;
        __m512 sc = _mm512_set1_ps(scale[m]);
        for (Py_ssize_t s0 = 0; s0 < n_samples; s0 += DOT_SAMPLES) {
            int n_rows = n_samples - s0 < DOT_SAMPLES ? (int)(n_samples - s0) : DOT_SAMPLES;
            memset(quads, 0, (size_t)(DOT_SAMPLES * n4 * 4));
            for (int q = 0; q < n_rows; q++) {
                memcpy(quads + q * n4 * 4, codes + ((s0 + q) * n_members + m) * n_neurons,
                       (size_t)n_neurons);
            }
            for (Py_ssize_t k0 = 0; k0 < n_classes; k0 += 16 * DOT_VECTORS) {
                __m512i acc[DOT_SAMPLES][DOT_VECTORS];
                for (int q = 0; q < DOT_SAMPLES; q++) {
                    for (int t = 0; t < DOT_VECTORS; t++) {
                        acc[q][t] = _mm512_setzero_si512();
                    }
                }
                for (Py_ssize_t j4 = 0; j4 < n4; j4++) {
                    const int8_t *w = Wm + (j4 * stride + k0) * 4;
                    __m512i b[DOT_VECTORS];
                    for (int t = 0; t < DOT_VECTORS; t++) {
                        b[t] = _mm512_loadu_si512((const void *)(w + 64 * t));
                    }
                    for (int q = 0; q < DOT_SAMPLES; q++) {
                        int32_t four;
                        memcpy(&four, quads + (q * n4 + j4) * 4, sizeof four);
                        __m512i a = _mm512_set1_epi32(four);
                        for (int t = 0; t < DOT_VECTORS; t++) {
                            acc[q][t] = _mm512_dpbusd_epi32(acc[q][t], a, b[t]);
                        }
                    }
                }
                for (int q = 0; q < n_rows; q++) {
                    float *o = out + (m * n_samples + s0 + q) * n_classes;
                    for (int t = 0; t < DOT_VECTORS; t++) {
                        Py_ssize_t k = k0 + 16 * t;
                        if (k >= n_classes) {
                            break;
                        }
                        int n = n_classes - k < 16 ? (int)(n_classes - k) : 16;
                        __mmask16 keep = (__mmask16)((1u << n) - 1u);
                        __m512 scaled = _mm512_mul_ps(_mm512_cvtepi32_ps(acc[q][t]), sc);
                        __m512 shifted = _mm512_add_ps(scaled, _mm512_maskz_loadu_ps(keep, bm + k));
                        _mm512_mask_storeu_ps(o + k, keep, shifted);
                    }
                }
            }
        }
    }
}
#endif

/* The dot products' logits on CPUs with AVX2 but no VNNI (logits_madd):
 * logits_dot's layout (Wp[m, j / 4, k, j % 4], rows of `stride` classes, a
 * multiple of NARROW), a vector of 8 classes x 4 neurons. vpmaddubsw
 * multiplies the codes' bytes (0 or 1, unsigned) by the weights (signed)
 * and adds pairs into int16: at most 2 * 128 in size, so it never
 * saturates; the int16 pairs of up to MADD_QUADS quads are added (at most
 * MADD_QUADS * 256 < 2**15: exact), then vpmaddwd with ones adds each
 * class's two pairs into int32 sums, which vpaddd continues over the next
 * quads. Exact integers, as the row sums' and logits_dot's; the scaling is
 * theirs (one rounded multiplication, then one rounded addition). Each
 * member's codes are first copied as 0/1 bytes into `quads` (n_samples
 * rounded up to MADD_SAMPLES rows of n4 * 4 bytes, zero-padded); then for
 * each block of MADD_VECTORS vectors of classes (the block's weights, n4 *
 * 32 * MADD_VECTORS bytes, stay in L1) every MADD_SAMPLES samples at a time.
 * logits_madd_portable makes the same integer sums one class at a time
 * (the twin that the tests compare with, and the loop where AVX2 is
 * missing). */
#ifndef MADD_SAMPLES
#define MADD_SAMPLES 4
#endif
#ifndef MADD_VECTORS
#define MADD_VECTORS 2
#endif
#define MADD_QUADS 127

/* The 0/1 codes of member m of the samples 0..n_samples-1 in `quads`, in
 * blocks of `ways` samples (n_rows samples in all, a multiple of `ways`, the
 * rest zeros): code j of sample q is byte ((q / ways * n4 + j / 4) * ways +
 * q % ways) * 4 + j % 4, so that the 4-byte quads of a block's samples lie
 * side by side; past n_neurons, zeros. */
static void copy_quads(const uint8_t *codes, Py_ssize_t n_members, Py_ssize_t n_neurons,
                       Py_ssize_t n_samples, Py_ssize_t m, Py_ssize_t n4, Py_ssize_t n_rows,
                       int ways, uint8_t *quads)
{
    memset(quads, 0, (size_t)(n_rows * n4 * 4));
    for (Py_ssize_t q = 0; q < n_samples; q++) {
        const uint8_t *code = codes + (q * n_members + m) * n_neurons;
        uint8_t *block = quads + (q / ways * n4 * ways + q % ways) * 4;
        for (Py_ssize_t j = 0; j < n_neurons; j++) {
            block[(j / 4) * ways * 4 + j % 4] = code[j] != 0;
        }
    }
}

static void logits_madd_portable(const int8_t *Wp, Py_ssize_t n_members, Py_ssize_t n_neurons,
                                 Py_ssize_t n_classes, Py_ssize_t stride, const uint8_t *codes,
                                 Py_ssize_t n_samples, const float *scale, const float *bias,
                                 uint8_t *quads, float *out)
{
    Py_ssize_t n4 = (n_neurons + 3) / 4;
    for (Py_ssize_t m = 0; m < n_members; m++) {
        const int8_t *Wm = Wp + m * n4 * stride * 4;
        const float *bm = bias + m * n_classes;
        copy_quads(codes, n_members, n_neurons, n_samples, m, n4, n_samples, 1, quads);
        for (Py_ssize_t s = 0; s < n_samples; s++) {
            const uint8_t *a = quads + s * n4 * 4;
            float *o = out + (m * n_samples + s) * n_classes;
            for (Py_ssize_t k = 0; k < n_classes; k++) {
                int32_t acc = 0;
                for (Py_ssize_t j4 = 0; j4 < n4; j4++) {
                    const int8_t *w = Wm + (j4 * stride + k) * 4;
                    for (int i = 0; i < 4; i++) {
                        acc += (int32_t)a[j4 * 4 + i] * (int32_t)w[i];
                    }
                }
                float scaled = (float)acc * scale[m];
                o[k] = scaled + bm[k];
            }
        }
    }
}

#if defined(SKD_X86)
__attribute__((target("avx2")))
static void logits_madd_avx2(const int8_t *Wp, Py_ssize_t n_members, Py_ssize_t n_neurons,
                             Py_ssize_t n_classes, Py_ssize_t stride, const uint8_t *codes,
                             Py_ssize_t n_samples, const float *scale, const float *bias,
                             uint8_t *quads, float *out)
{
    Py_ssize_t n4 = (n_neurons + 3) / 4;
    Py_ssize_t n_rows = (n_samples + MADD_SAMPLES - 1) / MADD_SAMPLES * MADD_SAMPLES;
    const __m256i ones = _mm256_set1_epi16(1);
    for (Py_ssize_t m = 0; m < n_members; m++) {
        const int8_t *Wm = Wp + m * n4 * stride * 4;
        const float *bm = bias + m * n_classes;
        const __m256 sc = _mm256_set1_ps(scale[m]);
        copy_quads(codes, n_members, n_neurons, n_samples, m, n4, n_rows, MADD_SAMPLES, quads);
        for (Py_ssize_t k0 = 0; k0 < n_classes; k0 += 8 * MADD_VECTORS) {
            for (Py_ssize_t s0 = 0; s0 < n_samples; s0 += MADD_SAMPLES) {
                const uint8_t *a = quads + s0 * n4 * 4; /* the block's quads, side by side */
                __m256i sums[MADD_SAMPLES][MADD_VECTORS];
                for (int q = 0; q < MADD_SAMPLES; q++) {
                    for (int t = 0; t < MADD_VECTORS; t++) {
                        sums[q][t] = _mm256_setzero_si256();
                    }
                }
                for (Py_ssize_t c0 = 0; c0 < n4; c0 += MADD_QUADS) {
                    Py_ssize_t c1 = c0 + MADD_QUADS < n4 ? c0 + MADD_QUADS : n4;
                    __m256i acc[MADD_SAMPLES][MADD_VECTORS];
                    for (int q = 0; q < MADD_SAMPLES; q++) {
                        for (int t = 0; t < MADD_VECTORS; t++) {
                            acc[q][t] = _mm256_setzero_si256();
                        }
                    }
                    for (Py_ssize_t j4 = c0; j4 < c1; j4++) {
                        const int8_t *w = Wm + (j4 * stride + k0) * 4;
                        __m256i b[MADD_VECTORS];
                        for (int t = 0; t < MADD_VECTORS; t++) {
                            b[t] = _mm256_loadu_si256((const __m256i *)(w + 32 * t));
                        }
                        for (int q = 0; q < MADD_SAMPLES; q++) {
                            int32_t four;
                            memcpy(&four, a + (j4 * MADD_SAMPLES + q) * 4, sizeof four);
                            __m256i x = _mm256_set1_epi32(four);
                            for (int t = 0; t < MADD_VECTORS; t++) {
                                acc[q][t] = _mm256_add_epi16(acc[q][t],
                                                             _mm256_maddubs_epi16(x, b[t]));
                            }
                        }
                    }
                    for (int q = 0; q < MADD_SAMPLES; q++) {
                        for (int t = 0; t < MADD_VECTORS; t++) {
                            sums[q][t] = _mm256_add_epi32(sums[q][t],
                                                          _mm256_madd_epi16(acc[q][t], ones));
                        }
                    }
                }
                int n_out = n_samples - s0 < MADD_SAMPLES ? (int)(n_samples - s0) : MADD_SAMPLES;
                for (int t = 0; t < MADD_VECTORS; t++) {
                    Py_ssize_t k = k0 + 8 * t;
                    if (k >= n_classes) {
                        break;
                    }
                    int n = n_classes - k < 8 ? (int)(n_classes - k) : 8;
                    /* lanes below n: all ones */
                    __m256i keep = _mm256_cmpgt_epi32(_mm256_set1_epi32(n),
                                                      _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7));
                    __m256 shift = _mm256_maskload_ps(bm + k, keep);
                    for (int q = 0; q < n_out; q++) {
                        __m256 scaled = _mm256_mul_ps(_mm256_cvtepi32_ps(sums[q][t]), sc);
                        _mm256_maskstore_ps(out + (m * n_samples + s0 + q) * n_classes + k, keep,
                                            _mm256_add_ps(scaled, shift));
                    }
                }
            }
        }
    }
}
#endif

/* Whether logits_madd runs its AVX2 loop here. */
static int has_madd(void)
{
#if defined(SKD_X86)
    return __builtin_cpu_supports("avx2") != 0;
#else
    return 0;
#endif
}

static void logits_madd(const int8_t *Wp, Py_ssize_t n_members, Py_ssize_t n_neurons,
                        Py_ssize_t n_classes, Py_ssize_t stride, const uint8_t *codes,
                        Py_ssize_t n_samples, const float *scale, const float *bias,
                        int portable, uint8_t *quads, float *out)
{
#if defined(SKD_X86)
    if (!portable && has_madd()) {
        logits_madd_avx2(Wp, n_members, n_neurons, n_classes, stride, codes, n_samples, scale,
                         bias, quads, out);
        return;
    }
#endif
    (void)portable;
    logits_madd_portable(Wp, n_members, n_neurons, n_classes, stride, codes, n_samples, scale,
                         bias, quads, out);
}

/* ---- Batch logits from tables of subset sums (the method of the Four Russians) ----
 *
 * A code's logit of class k is the sum of the weights W[j, k] of its ones.
 * Grouped in quads of neurons, it is the sum over the quads g of T_g[b_g, k],
 * where b_g is the code's nibble of quad g and T_g[b, k] the sum of the rows
 * of quad g that b selects: 16 entries a quad, built from the quad's 4 rows
 * with 11 additions (each entry the one without its highest bit plus one
 * row). For a block of TABLE_WIDTH classes the tables of every quad of a
 * member (n4 * 16 * TABLE_WIDTH int16, 24 KB for 192 neurons) stay in L1
 * while every code of the batch adds its n4 entries: 48 vector additions a
 * code, member and 16 classes, where the dot products make 48 vpmaddubsw and
 * the row sums 96 additions. The same exact integer sums (int16 arithmetic
 * wraps modulo 2^16, so the sum is exact whenever the final sum fits: at
 * most 255 ones a code, the caller's check), the same scaling. */
#define TABLE_WIDTH 16
#define TABLE_SAMPLES 8

/* Quads whose tables are built at a time (their tables, QUAD_CHUNK * 16 *
 * TABLE_WIDTH int16, 24 KB, stay in L1 with room to spare); a code's sums
 * over the quads of the next chunks continue from `partial`. The benchmark
 * model's 48 quads are one chunk; chunks of 24 or 12 quads measured 1.3 and
 * 1.5 times slower there (the partial sums stored and loaded between
 * chunks). */
#ifndef QUAD_CHUNK
#define QUAD_CHUNK 48
#endif

/* nib: the byte offset of each code's entry in its quad's table within the
 * quad's chunk, ((g % QUAD_CHUNK) * 16 + nibble) * TABLE_WIDTH * 2 (below
 * 2^15), for member m of every sample, the samples in blocks of
 * TABLE_SAMPLES whose entries of a quad lie side by side: code s's of quad
 * g at ((s / TABLE_SAMPLES * n4 + g) * TABLE_SAMPLES + s % TABLE_SAMPLES).
 * uint16: the AVX2 loop takes a quad's 8 offsets in two 64-bit loads apart
 * with shifts, 1.25 times faster than uint32 offsets (Zen 3). */
static void table_offsets(const uint8_t *codes, Py_ssize_t n_members, Py_ssize_t n_neurons,
                          Py_ssize_t n_samples, Py_ssize_t m, Py_ssize_t n4, uint16_t *nib)
{
    for (Py_ssize_t s = 0; s < n_samples; s++) {
        const uint8_t *code = codes + (s * n_members + m) * n_neurons;
        uint16_t *block = nib + s / TABLE_SAMPLES * n4 * TABLE_SAMPLES + s % TABLE_SAMPLES;
        for (Py_ssize_t g = 0; g < n4; g++) {
            unsigned b = 0;
            for (int i = 0; i < 4 && 4 * g + i < n_neurons; i++) {
                b |= (unsigned)(code[4 * g + i] != 0) << i;
            }
            block[g * TABLE_SAMPLES] =
                (uint16_t)(((g % QUAD_CHUNK) * 16 + b) * TABLE_WIDTH * sizeof(int16_t));
        }
    }
}

/* The row j of member Wm from class k0, or zeros past the member's neurons */
SKD_INLINE const int8_t *table_row(const int8_t *Wm, Py_ssize_t j, Py_ssize_t n_neurons,
                                   Py_ssize_t stride, Py_ssize_t k0, const int8_t *zeros)
{
    return j < n_neurons ? Wm + j * stride + k0 : zeros;
}

/* The highest bit of b (1 <= b < 16) and the entry below it: T[b] = T[low] + row[bit] */
static const uint8_t TABLE_BIT[16] = {0, 0, 1, 1, 2, 2, 2, 2, 3, 3, 3, 3, 3, 3, 3, 3};

static void logits_tables_portable(const int8_t *W, Py_ssize_t n_members, Py_ssize_t n_neurons,
                                   Py_ssize_t n_classes, Py_ssize_t stride,
                                   const uint8_t *codes, Py_ssize_t n_samples,
                                   const float *scale, const float *bias, uint16_t *nib,
                                   int16_t *T, const int8_t *zeros, float *out)
{
    Py_ssize_t n4 = (n_neurons + 3) / 4;
    int16_t *partial = T + QUAD_CHUNK * 16 * TABLE_WIDTH; /* n_samples x TABLE_WIDTH */
    for (Py_ssize_t m = 0; m < n_members; m++) {
        const int8_t *Wm = W + m * n_neurons * stride;
        const float *bm = bias + m * n_classes;
        table_offsets(codes, n_members, n_neurons, n_samples, m, n4, nib);
        for (Py_ssize_t k0 = 0; k0 < n_classes; k0 += TABLE_WIDTH) {
            memset(partial, 0, (size_t)(n_samples * TABLE_WIDTH) * sizeof *partial);
            for (Py_ssize_t c0 = 0; c0 < n4; c0 += QUAD_CHUNK) {
                Py_ssize_t c1 = c0 + QUAD_CHUNK < n4 ? c0 + QUAD_CHUNK : n4;
                for (Py_ssize_t g = c0; g < c1; g++) {
                    int16_t *Tg = T + (g - c0) * 16 * TABLE_WIDTH;
                    for (int t = 0; t < TABLE_WIDTH; t++) {
                        Tg[t] = 0;
                    }
                    for (int b = 1; b < 16; b++) {
                        int bit = TABLE_BIT[b];
                        const int8_t *row = table_row(Wm, 4 * g + bit, n_neurons, stride, k0,
                                                      zeros);
                        const int16_t *low = Tg + (b ^ (1 << bit)) * TABLE_WIDTH;
                        for (int t = 0; t < TABLE_WIDTH; t++) {
                            Tg[b * TABLE_WIDTH + t] = (int16_t)(low[t] + row[t]);
                        }
                    }
                }
                for (Py_ssize_t s = 0; s < n_samples; s++) {
                    int16_t *acc = partial + s * TABLE_WIDTH;
                    const uint16_t *ns =
                        nib + s / TABLE_SAMPLES * n4 * TABLE_SAMPLES + s % TABLE_SAMPLES;
                    for (Py_ssize_t g = c0; g < c1; g++) {
                        const int16_t *entry = T + ns[g * TABLE_SAMPLES] / sizeof(int16_t);
                        for (int t = 0; t < TABLE_WIDTH; t++) {
                            acc[t] = (int16_t)(acc[t] + entry[t]);
                        }
                    }
                }
            }
            Py_ssize_t n_out = n_classes - k0 < TABLE_WIDTH ? n_classes - k0 : TABLE_WIDTH;
            for (Py_ssize_t s = 0; s < n_samples; s++) {
                const int16_t *acc = partial + s * TABLE_WIDTH;
                float *o = out + (m * n_samples + s) * n_classes + k0;
                for (Py_ssize_t t = 0; t < n_out; t++) {
                    float scaled = (float)acc[t] * scale[m];
                    o[t] = scaled + bm[k0 + t];
                }
            }
        }
    }
}

#if defined(SKD_X86)
/* logits_tables_portable with AVX2: a quad's 16 entries of 16 classes built
 * in registers (11 additions), TABLE_SAMPLES codes' sums advanced side by
 * side; the same integer sums. */
__attribute__((target("avx2")))
static void logits_tables_avx2(const int8_t *W, Py_ssize_t n_members, Py_ssize_t n_neurons,
                               Py_ssize_t n_classes, Py_ssize_t stride, const uint8_t *codes,
                               Py_ssize_t n_samples, const float *scale, const float *bias,
                               uint16_t *nib, int16_t *T, const int8_t *zeros, float *out)
{
    Py_ssize_t n4 = (n_neurons + 3) / 4;
    const __m256i lanes = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    __m256i *partial = (__m256i *)(T + QUAD_CHUNK * 16 * TABLE_WIDTH);
    for (Py_ssize_t m = 0; m < n_members; m++) {
        const int8_t *Wm = W + m * n_neurons * stride;
        const float *bm = bias + m * n_classes;
        const __m256 sc = _mm256_set1_ps(scale[m]);
        table_offsets(codes, n_members, n_neurons, n_samples, m, n4, nib);
        for (Py_ssize_t k0 = 0; k0 < n_classes; k0 += TABLE_WIDTH) {
            for (Py_ssize_t c0 = 0; c0 < n4; c0 += QUAD_CHUNK) {
                Py_ssize_t c1 = c0 + QUAD_CHUNK < n4 ? c0 + QUAD_CHUNK : n4;
                int first = c0 == 0, last = c1 == n4;
                for (Py_ssize_t g = c0; g < c1; g++) {
                    __m256i r[4], e[16];
                    for (int i = 0; i < 4; i++) {
                        const int8_t *row = table_row(Wm, 4 * g + i, n_neurons, stride, k0, zeros);
                        r[i] = _mm256_cvtepi8_epi16(_mm_loadu_si128((const __m128i *)row));
                    }
                    e[0] = _mm256_setzero_si256();
                    for (int b = 1; b < 16; b++) {
                        int bit = TABLE_BIT[b];
                        e[b] = b == (1 << bit) ? r[bit] : _mm256_add_epi16(e[b ^ (1 << bit)], r[bit]);
                    }
                    __m256i *Tg = (__m256i *)(T + (g - c0) * 16 * TABLE_WIDTH);
                    for (int b = 0; b < 16; b++) {
                        _mm256_store_si256(Tg + b, e[b]);
                    }
                }
                int n_out = n_classes - k0 < TABLE_WIDTH ? (int)(n_classes - k0) : TABLE_WIDTH;
                int whole = n_out == TABLE_WIDTH;
                __m256i keep_lo = _mm256_cmpgt_epi32(_mm256_set1_epi32(n_out), lanes);
                __m256i keep_hi = _mm256_cmpgt_epi32(_mm256_set1_epi32(n_out - 8), lanes);
                __m256 shift_lo = whole ? _mm256_loadu_ps(bm + k0) : _mm256_maskload_ps(bm + k0, keep_lo);
                __m256 shift_hi = whole ? _mm256_loadu_ps(bm + k0 + 8)
                                        : _mm256_maskload_ps(bm + k0 + 8, keep_hi);
                __m256i acc[TABLE_SAMPLES];
                for (Py_ssize_t s = 0; s < n_samples; s += TABLE_SAMPLES) {
                    int n_q = n_samples - s < TABLE_SAMPLES ? (int)(n_samples - s) : TABLE_SAMPLES;
                    const uint16_t *ns = nib + s * n4;
                    for (int q = 0; q < n_q; q++) {
                        acc[q] = first ? _mm256_setzero_si256() : partial[s + q];
                    }
                    if (n_q == TABLE_SAMPLES) {
                        for (Py_ssize_t g = c0; g < c1; g++) {
                            uint64_t words[2];
                            memcpy(words, ns + g * TABLE_SAMPLES, sizeof words);
                            for (int q = 0; q < TABLE_SAMPLES; q++) {
                                size_t e = (size_t)(words[q / 4] >> (16 * (q % 4)) & 0xffff);
                                const __m256i *entry = (const __m256i *)((const char *)T + e);
                                acc[q] = _mm256_add_epi16(acc[q], _mm256_load_si256(entry));
                            }
                        }
                    } else {
                        for (int q = 0; q < n_q; q++) {
                            __m256i a = acc[q];
                            for (Py_ssize_t g = c0; g < c1; g++) {
                                size_t e = ns[g * TABLE_SAMPLES + q];
                                a = _mm256_add_epi16(a, _mm256_load_si256(
                                                            (const __m256i *)((const char *)T + e)));
                            }
                            acc[q] = a;
                        }
                    }
                    if (!last) {
                        for (int q = 0; q < n_q; q++) {
                            partial[s + q] = acc[q];
                        }
                        continue;
                    }
                    for (int q = 0; q < n_q; q++) {
                        float *o = out + (m * n_samples + s + q) * n_classes + k0;
                        __m256 lo = _mm256_cvtepi32_ps(
                            _mm256_cvtepi16_epi32(_mm256_castsi256_si128(acc[q])));
                        __m256 hi = _mm256_cvtepi32_ps(
                            _mm256_cvtepi16_epi32(_mm256_extracti128_si256(acc[q], 1)));
                        __m256 first_half = _mm256_add_ps(_mm256_mul_ps(lo, sc), shift_lo);
                        __m256 second_half = _mm256_add_ps(_mm256_mul_ps(hi, sc), shift_hi);
                        if (whole) {
                            _mm256_storeu_ps(o, first_half);
                            _mm256_storeu_ps(o + 8, second_half);
                        } else {
                            _mm256_maskstore_ps(o, keep_lo, first_half);
                            _mm256_maskstore_ps(o + 8, keep_hi, second_half);
                        }
                    }
                }
            }
        }
    }
}
#endif

static void logits_tables(const int8_t *W, Py_ssize_t n_members, Py_ssize_t n_neurons,
                          Py_ssize_t n_classes, Py_ssize_t stride, const uint8_t *codes,
                          Py_ssize_t n_samples, const float *scale, const float *bias,
                          int portable, uint16_t *nib, int16_t *T, const int8_t *zeros,
                          float *out)
{
#if defined(SKD_X86)
    if (!portable && has_madd()) {
        logits_tables_avx2(W, n_members, n_neurons, n_classes, stride, codes, n_samples, scale,
                           bias, nib, T, zeros, out);
        return;
    }
#endif
    (void)portable;
    logits_tables_portable(W, n_members, n_neurons, n_classes, stride, codes, n_samples, scale,
                           bias, nib, T, zeros, out);
}

/* Codes a tile of logits_amx holds. */
#define AMX_ROWS 16

#if defined(SKD_X86) && defined(__linux__)
#include <cpuid.h>
#include <sys/syscall.h>
#include <unistd.h>
#define SKD_AMX 1
/* The logits of `logits` from AMX tiles (Intel's Advanced Matrix
 * Extensions, TDPBUSD: a 16 x 64 tile of unsigned bytes times a 16 x 64
 * tile of signed bytes in quads, into 16 x 16 int32 sums): the layout of
 * logits_dot (Wp[m, j / 4, k, j % 4], rows of `stride` classes), the codes
 * of AMX_ROWS samples copied into `a` (AMX_ROWS rows of `arow` bytes,
 * zero-padded), two tiles of 16 classes at a time over every neuron (the
 * zeros of a code add nothing). The sums are exact integers, as the row
 * sums' and the dot products'; their scaling is logits_dot's (one rounded
 * multiplication, then one rounded addition). `c` holds 16 x 32 int32. */
typedef struct {
    uint8_t palette, start_row, reserved[14];
    uint16_t colsb[16];
    uint8_t rows[16];
} TileConfig;

__attribute__((target("amx-tile,amx-int8,avx512f")))
static void logits_amx(const int8_t *Wp, Py_ssize_t n_members, Py_ssize_t n_neurons,
                       Py_ssize_t n_classes, Py_ssize_t stride, const uint8_t *codes,
                       Py_ssize_t n_samples, const float *scale, const float *bias, uint8_t *a,
                       int32_t *c, float *out)
{
    Py_ssize_t n4 = (n_neurons + 3) / 4, full = n4 / 16, rest = n4 % 16;
    Py_ssize_t arow = (full + (rest > 0)) * 64;
    TileConfig config;
    memset(&config, 0, sizeof config);
    config.palette = 1;
    /* tmm0 / tmm5 the sums of two tiles of 16 classes, tmm1 a tile of codes
     * over 64 neurons, tmm2 / tmm6 the two tiles of weights; tmm3, tmm4 and
     * tmm7 the same over the last rest * 4 neurons */
    static const int wide[] = {0, 1, 2, 5, 6};
    for (int t = 0; t < 5; t++) {
        config.rows[wide[t]] = 16;
        config.colsb[wide[t]] = 64;
    }
    if (rest) {
        config.rows[3] = 16;
        config.colsb[3] = (uint16_t)(rest * 4);
        config.rows[4] = config.rows[7] = (uint8_t)rest;
        config.colsb[4] = config.colsb[7] = 64;
    }
    _tile_loadconfig(&config);
    for (Py_ssize_t m = 0; m < n_members; m++) {
        const int8_t *Wm = Wp + m * n4 * stride * 4;
        const float *bm = bias + m * n_classes;
        __m512 sc = _mm512_set1_ps(scale[m]);
        for (Py_ssize_t s0 = 0; s0 < n_samples; s0 += AMX_ROWS) {
            int n_rows = n_samples - s0 < AMX_ROWS ? (int)(n_samples - s0) : AMX_ROWS;
            memset(a, 0, (size_t)(AMX_ROWS * arow));
            for (int q = 0; q < n_rows; q++) {
                memcpy(a + q * arow, codes + ((s0 + q) * n_members + m) * n_neurons,
                       (size_t)n_neurons);
            }
            /* two tiles of classes at a time: stride is a multiple of 64 */
            for (Py_ssize_t k0 = 0; k0 < n_classes; k0 += 32) {
                const int8_t *w = Wm + k0 * 4;
                _tile_zero(0);
                _tile_zero(5);
                for (Py_ssize_t t = 0; t < full; t++) {
                    _tile_loadd(1, a + t * 64, arow);
                    _tile_loadd(2, w + t * 16 * stride * 4, stride * 4);
                    _tile_loadd(6, w + t * 16 * stride * 4 + 64, stride * 4);
                    _tile_dpbusd(0, 1, 2);
                    _tile_dpbusd(5, 1, 6);
                }
                if (rest) {
                    _tile_loadd(3, a + full * 64, arow);
                    _tile_loadd(4, w + full * 16 * stride * 4, stride * 4);
                    _tile_loadd(7, w + full * 16 * stride * 4 + 64, stride * 4);
                    _tile_dpbusd(0, 3, 4);
                    _tile_dpbusd(5, 3, 7);
                }
                _tile_stored(0, c, 128);
                _tile_stored(5, c + 16, 128);
                for (int h = 0; h < 2; h++) {
                    Py_ssize_t k = k0 + 16 * h;
                    if (k >= n_classes) {
                        break;
                    }
                    int n = n_classes - k < 16 ? (int)(n_classes - k) : 16;
                    __mmask16 keep = (__mmask16)((1u << n) - 1u);
                    __m512 shift = _mm512_maskz_loadu_ps(keep, bm + k);
                    for (int q = 0; q < n_rows; q++) {
                        __m512i sums = _mm512_loadu_si512((const void *)(c + q * 32 + 16 * h));
                        __m512 scaled = _mm512_mul_ps(_mm512_cvtepi32_ps(sums), sc);
                        _mm512_mask_storeu_ps(out + (m * n_samples + s0 + q) * n_classes + k,
                                              keep, _mm512_add_ps(scaled, shift));
                    }
                }
            }
        }
    }
    _tile_release();
}

/* Whether logits_amx runs here: the CPU has AMX-INT8 and Linux lets this
 * process use the tiles' state (asked once, with the GIL held). */
static int has_amx(void)
{
    static int state = -1;
    if (state < 0) {
        unsigned eax, ebx, ecx, edx;
        /* CPUID leaf 7: EDX bit 24 AMX-TILE, bit 25 AMX-INT8 */
        int cpu = __get_cpuid_count(7, 0, &eax, &ebx, &ecx, &edx) && (edx >> 24 & 1) &&
                  (edx >> 25 & 1) && __builtin_cpu_supports("avx512f");
        /* ARCH_REQ_XCOMP_PERM (0x1023) for XFEATURE_XTILEDATA (18) */
        state = cpu && syscall(SYS_arch_prctl, 0x1023, 18) == 0;
    }
    return state;
}
#else
static int has_amx(void)
{
    return 0;
}
#endif

/* Whether project_tiles is the faster batch projection here: measured on
 * AVX-512 (32 vector registers hold a group's 16 sums) and on AMD's Zen 3
 * with AVX2 (16 registers: the sums go through L1 between pixels, and the
 * tiles still beat project_many, 1.3 to 1.65 times, paired; tiles of 16 or 8
 * samples, whose sums would fit in registers, measured 5 to 7 times slower,
 * not pursued); on NEON (unmeasured) project_many stays. */
static int has_tiles(void)
{
#if defined(SKD_X86)
    return __builtin_cpu_supports("avx512f") || __builtin_cpu_supports("avx2");
#else
    return 0;
#endif
}

/* Whether logits_dot runs on this CPU. */
static int has_dot(void)
{
#if defined(SKD_X86)
    return __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512bw") &&
           __builtin_cpu_supports("avx512vnni");
#else
    return 0;
#endif
}

/* The 8 partial sums of numpy's leaf of n values (8 <= n <= 128): r[k] =
 * a[k] + a[k + 8] + ... over the whole blocks of 8, in order. */
SKD_INLINE void leaf_start(const float *a, float r[8])
{
    for (int k = 0; k < 8; k++) {
        r[k] = a[k];
    }
}

SKD_INLINE void leaf_step(const float *a, float r[8])
{
    for (int k = 0; k < 8; k++) {
        r[k] += a[k];
    }
}

/* numpy's leaf of n values (n <= 128): 8 partial sums, combined pairwise,
 * then the values past the last whole block one by one */
SKD_INLINE float leaf_finish(const float *a, Py_ssize_t n, const float r[8])
{
    float res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
    for (Py_ssize_t i = n - (n % 8); i < n; i++) {
        res += a[i];
    }
    return res;
}

/* numpy's pairwise summation of float32 (pairwise_sum in numpy's
 * numpy/_core/src/umath/loops_utils.h.src, which np.add.reduce runs on a
 * contiguous row): the same additions in the same order, so the same bits;
 * tests/test_kernels.py checks it against numpy for many lengths. */
static float pairwise_sum(const float *a, Py_ssize_t n)
{
    if (n < 8) {
        float res = 0.0f;
        for (Py_ssize_t i = 0; i < n; i++) {
            res += a[i];
        }
        return res;
    }
    if (n <= 128) {
        float r[8];
        leaf_start(a, r);
        for (Py_ssize_t i = 8; i < n - (n % 8); i += 8) {
            leaf_step(a + i, r);
        }
        return leaf_finish(a, n, r);
    }
    Py_ssize_t n2 = n / 2;
    n2 -= n2 % 8;
    const float *b = a + n2;
    Py_ssize_t m = n - n2;
    if (n2 >= 8 && m <= 128) {
        /* two leaves (n2 <= m): their additions side by side, two chains
         * of dependent additions instead of one, the same sums */
        float r[8], q[8];
        leaf_start(a, r);
        leaf_start(b, q);
        Py_ssize_t i = 8;
        for (; i < n2 - (n2 % 8); i += 8) {
            leaf_step(a + i, r);
            leaf_step(b + i, q);
        }
        for (; i < m - (m % 8); i += 8) {
            leaf_step(b + i, q);
        }
        return leaf_finish(a, n2, r) + leaf_finish(b, m, q);
    }
    return pairwise_sum(a, n2) + pairwise_sum(b, m);
}

/* The largest of a[0..n) (n >= 1), or NaN where one is NaN (numpy's max). The
 * floats are compared through integers that sort as they do (-0 below +0, NaN
 * bits outside), a max the compiler vectorises without -ffast-math. */
SKD_INLINE float row_max(const float *a, Py_ssize_t n)
{
    int32_t top = INT32_MIN;
    uint32_t nan = 0;
    for (Py_ssize_t i = 0; i < n; i++) {
        uint32_t u;
        memcpy(&u, a + i, sizeof u);
        int32_t key = (int32_t)(u ^ ((0u - (u >> 31)) >> 1));
        top = key > top ? key : top;
        nan |= (u & 0x7fffffffu) > 0x7f800000u;
    }
    if (nan) {
        return NAN;
    }
    uint32_t u = (uint32_t)top ^ ((0u - ((uint32_t)top >> 31)) >> 1);
    float peak;
    memcpy(&peak, &u, sizeof peak);
    return peak;
}

/* numpy's argmax of a[0..n): the first maximum, or the first NaN. */
SKD_INLINE Py_ssize_t row_argmax(const float *a, Py_ssize_t n)
{
    float peak = row_max(a, n);
    Py_ssize_t i = 0;
    if (peak != peak) {
        while (a[i] == a[i]) {
            i++;
        }
    } else {
        while (a[i] != peak) { /* -0 == +0: the first of either, as numpy */
            i++;
        }
    }
    return i;
}

/* An unsigned key of a float that sorts as the float does, with -0 and +0 one
 * key (they compare equal, as in numpy's partition). */
SKD_INLINE uint32_t float_key(float v)
{
    uint32_t u;
    memcpy(&u, &v, sizeof u);
    u = u == 0x80000000u ? 0u : u;
    return u ^ ((0u - (u >> 31)) | 0x80000000u);
}

/* O[row, :] = the k largest of F[row, :] (n values, 1 <= k < n), the lowest
 * indices first among values equal to the k-th largest: the rule of
 * skdroso._core.encoding.binarize_top. The k-th largest key is found a bit at
 * a time, from the highest bit in which the keys differ: the largest t with
 * at least k keys >= t, each step one branch-free count that the compiler
 * vectorises (a quickselect's unpredictable branches made it slower than
 * numpy's partition: 64 rows of 192, 96 ones: quickselect 0.14 ms, numpy 0.043,
 * this 0.034 with every bit; with AVX-512 masks, top_k_row_avx512, 0.025
 * against 0.035 a query of 64 rows, paired at load 1.5). The portable loop
 * stops as soon as exactly k keys reach the threshold (about half the bits
 * for the benchmark's activations). The keys' loop is vectorised (keys[0]
 * read once, no aliasing): 0.24 against 0.47 us a row of 192 keys when it
 * was not (AMD EPYC, Zen 3; four rows' searches side by side in AVX2 gained
 * nothing more). `keys` holds n uint32 of scratch; `portable` keeps the
 * portable loop (for the tests). */
#if defined(SKD_X86)
/* One row of top_k after its keys, with AVX-512 compare masks: each bit
 * step's count is 16 keys a compare and a popcount (the portable loop's
 * candidates and counts: the same threshold), then the ones above the
 * threshold and the first `missing` keys equal to it, in index order, found
 * 16 at a time (the portable loop scans them one by one). */
__attribute__((target("avx512f,avx512bw,avx512vl,popcnt,bmi")))
static void top_k_row_avx512(const uint32_t *keys, Py_ssize_t n, Py_ssize_t k, int bit,
                             uint32_t threshold, uint8_t *o)
{
    Py_ssize_t whole = n / 16 * 16;
    __mmask16 tail = (__mmask16)((1u << (n % 16)) - 1u);
    __m512i last = _mm512_maskz_loadu_epi32(tail, keys + whole);
    for (; bit >= 0; bit--) {
        uint32_t candidate = threshold | (1u << bit);
        __m512i c = _mm512_set1_epi32((int)candidate);
        Py_ssize_t count = _mm_popcnt_u32(_mm512_mask_cmpge_epu32_mask(tail, last, c));
        for (Py_ssize_t j = 0; j < whole; j += 16) {
            __m512i v = _mm512_loadu_si512((const void *)(keys + j));
            count += _mm_popcnt_u32(_mm512_cmpge_epu32_mask(v, c));
        }
        threshold = count >= k ? candidate : threshold;
    }
    __m512i t = _mm512_set1_epi32((int)threshold);
    __m128i one = _mm_set1_epi8(1);
    Py_ssize_t missing = k;
    for (Py_ssize_t j = 0; j < n; j += 16) {
        __mmask16 in = j < whole ? (__mmask16)0xFFFF : tail;
        __m512i v = _mm512_maskz_loadu_epi32(in, keys + j);
        __mmask16 above = _mm512_mask_cmpgt_epu32_mask(in, v, t);
        _mm_mask_storeu_epi8(o + j, in, _mm_maskz_mov_epi8(above, one));
        missing -= _mm_popcnt_u32(above);
    }
    for (Py_ssize_t j = 0; j < n && missing > 0; j += 16) {
        __mmask16 in = j < whole ? (__mmask16)0xFFFF : tail;
        unsigned equal = _mm512_mask_cmpeq_epu32_mask(in, _mm512_maskz_loadu_epi32(in, keys + j), t);
        for (; equal && missing > 0; equal &= equal - 1, missing--) {
            o[j + _tzcnt_u32(equal)] = 1;
        }
    }
}
#endif

/* The portable bit search of one row: from `bit` down, the largest
 * threshold with at least k keys >= it, stopping where exactly k reach it
 * (then the lower bits change nothing: the k keys are the k largest, the
 * k-th largest and every key equal to it among them) */
SKD_INLINE uint32_t top_k_search(const uint32_t *keys, Py_ssize_t n, Py_ssize_t k, int bit,
                                 uint32_t threshold)
{
    for (; bit >= 0; bit--) {
        uint32_t candidate = threshold | (1u << bit);
        uint32_t count = 0; /* 32-bit lanes: the count vectorises with the keys */
        for (Py_ssize_t j = 0; j < n; j++) {
            count += (uint32_t)(keys[j] >= candidate);
        }
        threshold = (Py_ssize_t)count >= k ? candidate : threshold;
        if ((Py_ssize_t)count == k) {
            break;
        }
    }
    return threshold;
}

/* keys[0..n) of row f, the highest bit in which they differ (-1: all one
 * key) and the bits above it, which every key shares: the search's start */
SKD_INLINE void top_k_start(const float *restrict f, Py_ssize_t n, uint32_t *restrict keys,
                            int *bit, uint32_t *threshold)
{
    /* keys[0] read once and no aliasing: a loop the compiler vectorises */
    uint32_t first = float_key(f[0]), differ = 0;
    for (Py_ssize_t j = 0; j < n; j++) {
        uint32_t key = float_key(f[j]);
        keys[j] = key;
        differ |= key ^ first;
    }
    int b = 31;
    while (b >= 0 && !(differ >> b)) {
        b--;
    }
    *bit = b;
    *threshold = b < 0 ? keys[0] : b == 31 ? 0 : keys[0] & ~((2u << b) - 1u);
}

/* o = the keys above the threshold, then the first `missing` keys equal to
 * it, in index order */
SKD_INLINE void top_k_ones(const uint32_t *keys, Py_ssize_t n, Py_ssize_t k, uint32_t threshold,
                           uint8_t *o)
{
    Py_ssize_t above = 0;
    for (Py_ssize_t j = 0; j < n; j++) {
        o[j] = (uint8_t)(keys[j] > threshold);
        above += keys[j] > threshold;
    }
    Py_ssize_t missing = k - above;
    for (Py_ssize_t j = 0; j < n && missing > 0; j++) {
        if (keys[j] == threshold) {
            o[j] = 1;
            missing--;
        }
    }
}

/* `keys` holds n uint32 of scratch. */
SKD_CLONES_512
static void top_k(const float *F, Py_ssize_t n_rows, Py_ssize_t n, Py_ssize_t k, uint32_t *keys,
                  int portable, uint8_t *O)
{
#if defined(SKD_X86)
    int masks = !portable && __builtin_cpu_supports("avx512f") &&
                __builtin_cpu_supports("avx512bw") && __builtin_cpu_supports("avx512vl");
#else
    (void)portable;
#endif
    for (Py_ssize_t row = 0; row < n_rows; row++) {
        int bit;
        uint32_t threshold;
        top_k_start(F + row * n, n, keys, &bit, &threshold);
#if defined(SKD_X86)
        if (masks) {
            top_k_row_avx512(keys, n, k, bit, threshold, O + row * n);
            continue;
        }
#endif
        threshold = top_k_search(keys, n, k, bit, threshold);
        top_k_ones(keys, n, k, threshold, O + row * n);
    }
}

/* ---- numpy's float32 exp, bit for bit ----
 *
 * numpy computes exp of float32 arrays with its own loop where it was built
 * for AVX2 and FMA3 or AVX-512F and the CPU has them (simd_exp_FLOAT in
 * numpy/_core/src/umath/loops_exponent_log.dispatch.c.src), and with libm's
 * expf elsewhere. Both are reproduced here, so that a softmax can run its
 * exp in the same pass as its shift and its sums (each row while it is in
 * L1) with numpy's bits:
 *
 * - EXP_NUMPY_SIMD: numpy's algorithm, lane by lane the same operations.
 *   NaN gives numpy's NaN, x >= XMAX gives +inf, x <= XMIN gives 0;
 *   otherwise k = x * log2(e) rounded to an integer (by adding and
 *   subtracting 1.5 * 2^23), y = x + k * C1 + k * C2 (two FMAs: Cody and
 *   Waite's reduction; numpy's third FMA adds k * 0, which changes at most
 *   the sign of a zero y, and no polynomial below sees that), exp(y) as the
 *   quotient of a degree-5 and a degree-2 polynomial (Horner, FMAs), then
 *   times 2^k by adding k to the exponent's bits (where k <= -125: first
 *   times 2^-125 so, then one division by 2^(-125 - k), which rounds the
 *   denormal result once). The AVX-512F loop of numpy (_mm512_scalef_ps)
 *   rounds the same exact product once, so its bits are these too.
 * - EXP_LIBM: expf of the C library, numpy's fallback.
 *
 * Which one numpy's np.exp is on this machine (or neither: a numpy that
 * changed its loop) is decided once by skdroso._core.kernels, comparing
 * both with np.exp on probe values; where neither matches, numpy's exp
 * runs. The AVX2 loop and its portable twin (exp_numpy_lane) make the same
 * operations; tests/test_kernels.py compares them with each other and with
 * np.exp, and benchmarks/bench_exp.py with np.exp over every float32. */
#define EXP_NUMPY_SIMD 1
#define EXP_LIBM 2

#define EXP_XMAX 88.72283935546875f
#define EXP_XMIN -103.97208404541015625f
#define EXP_C1 -6.93145752e-1f
#define EXP_C2 -1.42860677e-6f
#define EXP_P0 9.999999999980870924916e-01f
#define EXP_P1 7.257664613233124478488e-01f
#define EXP_P2 2.473615434895520810817e-01f
#define EXP_P3 5.114512081637298353406e-02f
#define EXP_P4 6.757896990527504603057e-03f
#define EXP_P5 5.082762527590693718096e-04f
#define EXP_Q0 1.000000000000000000000e+00f
#define EXP_Q1 -2.742335390411667452936e-01f
#define EXP_Q2 2.159509375685829852307e-02f
#define EXP_MAGIC 0x1.800000p+23f
#define EXP_LOG2E 1.442695040888963407359924681001892137f
#define EXP_MIN_K -125.0f

/* numpy's exp of one float32, as one lane of its vector loop computes it */
static float exp_numpy_lane(float x)
{
    if (isnan(x)) {
        return NAN;
    }
    if (x >= EXP_XMAX) {
        return INFINITY;
    }
    if (x <= EXP_XMIN) {
        return 0.0f;
    }
    float k = x * EXP_LOG2E;
    k = k + EXP_MAGIC;
    k = k - EXP_MAGIC;
    float y = fmaf(k, EXP_C1, x);
    y = fmaf(k, EXP_C2, y);
    float num = fmaf(EXP_P5, y, EXP_P4);
    num = fmaf(num, y, EXP_P3);
    num = fmaf(num, y, EXP_P2);
    num = fmaf(num, y, EXP_P1);
    num = fmaf(num, y, EXP_P0);
    float den = fmaf(EXP_Q2, y, EXP_Q1);
    den = fmaf(den, y, EXP_Q0);
    float poly = num / den;
    int32_t shift = 0;
    if (k <= EXP_MIN_K) {
        shift = (int32_t)(EXP_MIN_K - k);
        k = EXP_MIN_K;
    }
    uint32_t u;
    memcpy(&u, &poly, sizeof u);
    u += (uint32_t)((int32_t)k * (1 << 23)); /* k * 2^23: numpy's shift of k's bits */
    memcpy(&poly, &u, sizeof poly);
    if (shift > 0) {
        poly = poly / (float)(1 << shift);
    }
    return poly;
}

#if defined(SKD_X86)
/* The middle of numpy's exp on 8 lanes: k = rint(x log2(e)) (returned in
 * *k) and exp(x - k ln 2) as P / Q, before the scaling by 2^k */
__attribute__((target("avx2,fma"))) SKD_INLINE __m256 exp_numpy8_poly(__m256 x, __m256 *k)
{
    __m256 kk = _mm256_mul_ps(x, _mm256_set1_ps(EXP_LOG2E));
    kk = _mm256_add_ps(kk, _mm256_set1_ps(EXP_MAGIC));
    kk = _mm256_sub_ps(kk, _mm256_set1_ps(EXP_MAGIC));
    __m256 y = _mm256_fmadd_ps(kk, _mm256_set1_ps(EXP_C1), x);
    y = _mm256_fmadd_ps(kk, _mm256_set1_ps(EXP_C2), y);
    __m256 num = _mm256_fmadd_ps(_mm256_set1_ps(EXP_P5), y, _mm256_set1_ps(EXP_P4));
    num = _mm256_fmadd_ps(num, y, _mm256_set1_ps(EXP_P3));
    num = _mm256_fmadd_ps(num, y, _mm256_set1_ps(EXP_P2));
    num = _mm256_fmadd_ps(num, y, _mm256_set1_ps(EXP_P1));
    num = _mm256_fmadd_ps(num, y, _mm256_set1_ps(EXP_P0));
    __m256 den = _mm256_fmadd_ps(_mm256_set1_ps(EXP_Q2), y, _mm256_set1_ps(EXP_Q1));
    den = _mm256_fmadd_ps(den, y, _mm256_set1_ps(EXP_Q0));
    *k = kk;
    return _mm256_div_ps(num, den);
}

/* poly * 2^k for k > -125: k added to the exponent's bits */
__attribute__((target("avx2,fma"))) SKD_INLINE __m256 exp_scaled(__m256 poly, __m256 k)
{
    __m256i e = _mm256_slli_epi32(_mm256_cvtps_epi32(k), 23);
    return _mm256_castsi256_ps(_mm256_add_epi32(_mm256_castps_si256(poly), e));
}

/* exp_numpy_lane of 8 lanes whose x are all in (EXP_PLAIN_MIN, EXP_XMAX),
 * none NaN: no lane takes a branch of numpy's masks (not NaN, not above
 * XMAX, not below XMIN, and k = rint(x log2(e)) > -125), so the masks'
 * blends would leave every lane as it is; the same operations otherwise. */
#define EXP_PLAIN_MIN -86.0f

__attribute__((target("avx2,fma"))) SKD_INLINE __m256 exp_numpy8_plain(__m256 x)
{
    __m256 k;
    __m256 poly = exp_numpy8_poly(x, &k);
    return exp_scaled(poly, k);
}

/* whether every lane of x is in (EXP_PLAIN_MIN, EXP_XMAX) (NaN is not) */
__attribute__((target("avx2,fma"))) SKD_INLINE int exp_plain(__m256 x)
{
    __m256 in = _mm256_and_ps(_mm256_cmp_ps(x, _mm256_set1_ps(EXP_PLAIN_MIN), _CMP_GT_OQ),
                              _mm256_cmp_ps(x, _mm256_set1_ps(EXP_XMAX), _CMP_LT_OQ));
    return _mm256_movemask_ps(in) == 0xff;
}

/* exp_numpy_lane on 8 lanes: numpy's AVX2 loop, its order of operations */
__attribute__((target("avx2,fma"))) SKD_INLINE __m256 exp_numpy8(__m256 x)
{
    const __m256 zero = _mm256_setzero_ps();
    __m256 nan = _mm256_cmp_ps(x, x, _CMP_NEQ_UQ);
    x = _mm256_blendv_ps(x, zero, nan);
    __m256 big = _mm256_cmp_ps(x, _mm256_set1_ps(EXP_XMAX), _CMP_GE_OQ);
    __m256 small = _mm256_cmp_ps(x, _mm256_set1_ps(EXP_XMIN), _CMP_LE_OQ);
    x = _mm256_blendv_ps(x, zero, _mm256_or_ps(_mm256_or_ps(nan, small), big));
    __m256 k;
    __m256 poly = exp_numpy8_poly(x, &k);
    const __m256 min_k = _mm256_set1_ps(EXP_MIN_K);
    __m256 tiny = _mm256_cmp_ps(k, min_k, _CMP_LE_OQ);
    if (_mm256_movemask_ps(tiny) == 0) {
        poly = exp_scaled(poly, k);
    } else {
        __m256 diff = _mm256_blendv_ps(zero, _mm256_sub_ps(min_k, k), tiny);
        __m256i power = _mm256_sllv_epi32(_mm256_set1_epi32(1), _mm256_cvtps_epi32(diff));
        poly = exp_scaled(poly, _mm256_max_ps(k, min_k));
        poly = _mm256_blendv_ps(poly, _mm256_div_ps(poly, _mm256_cvtepi32_ps(power)), tiny);
    }
    poly = _mm256_blendv_ps(poly, _mm256_set1_ps(NAN), nan);
    poly = _mm256_blendv_ps(poly, _mm256_set1_ps(INFINITY), big);
    return _mm256_blendv_ps(poly, zero, small);
}

/* a[i] = exp_numpy_lane(a[i] - shift) for i < n, 8 at a time (the last
 * values through a zero-padded copy) */
__attribute__((target("avx2,fma")))
static void exp_numpy_avx2(float *a, Py_ssize_t n, float shift)
{
    const __m256 s = _mm256_set1_ps(shift);
    Py_ssize_t i = 0;
    for (; i + 16 <= n; i += 16) {
        /* two vectors a step: independent chains side by side */
        __m256 x0 = _mm256_sub_ps(_mm256_loadu_ps(a + i), s);
        __m256 x1 = _mm256_sub_ps(_mm256_loadu_ps(a + i + 8), s);
        if (exp_plain(x0) & exp_plain(x1)) {
            _mm256_storeu_ps(a + i, exp_numpy8_plain(x0));
            _mm256_storeu_ps(a + i + 8, exp_numpy8_plain(x1));
        } else {
            _mm256_storeu_ps(a + i, exp_numpy8(x0));
            _mm256_storeu_ps(a + i + 8, exp_numpy8(x1));
        }
    }
    for (; i + 8 <= n; i += 8) {
        __m256 x = _mm256_sub_ps(_mm256_loadu_ps(a + i), s);
        _mm256_storeu_ps(a + i, exp_numpy8(x));
    }
    if (i < n) {
        float rest[8] = {0};
        memcpy(rest, a + i, (size_t)(n - i) * sizeof *a);
        _mm256_storeu_ps(rest, exp_numpy8(_mm256_sub_ps(_mm256_loadu_ps(rest), s)));
        memcpy(a + i, rest, (size_t)(n - i) * sizeof *a);
    }
}
#endif

#if defined(SKD_X86)
static int has_exp_avx2(void)
{
    return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
}
#endif

/* a[i] = exp(a[i] - shift) for i < n, with the bits of `variant`
 * (EXP_NUMPY_SIMD or EXP_LIBM); with `portable`, exp_numpy_lane even where
 * the AVX2 loop could run (the tests). a[i] - shift is the subtraction of
 * shift_rows (a shift of 0 leaves every value as it is, -0 included). */
static void exp_shifted(float *a, Py_ssize_t n, float shift, int variant, int portable)
{
    if (variant == EXP_LIBM) {
        for (Py_ssize_t i = 0; i < n; i++) {
            a[i] = expf(a[i] - shift);
        }
        return;
    }
#if defined(SKD_X86)
    if (!portable && has_exp_avx2()) {
        exp_numpy_avx2(a, n, shift);
        return;
    }
#endif
    (void)portable;
    for (Py_ssize_t i = 0; i < n; i++) {
        a[i] = exp_numpy_lane(a[i] - shift);
    }
}

/* A[row, :] -= max(A[row, :]) for every row of n values (a NaN is the maximum,
 * as numpy's max): the first step of softmax.py's softmax. */
SKD_CLONES
static void shift_rows(float *A, Py_ssize_t n_rows, Py_ssize_t n)
{
    for (Py_ssize_t row = 0; row < n_rows; row++) {
        float *a = A + row * n;
        float peak = row_max(a, n);
        for (Py_ssize_t i = 0; i < n; i++) {
            a[i] -= peak;
        }
    }
}

/* a[lo..hi) /= total */
SKD_INLINE void divide(float *a, Py_ssize_t lo, Py_ssize_t hi, float total)
{
    for (Py_ssize_t i = lo; i < hi; i++) {
        a[i] /= total;
    }
}

/* a[0..n) /= sum(a) in numpy's pairwise order: softmax.py's last step. */
SKD_INLINE void normalise_row(float *a, Py_ssize_t n)
{
    divide(a, 0, n, pairwise_sum(a, n));
}

/* Every row of E (n_rows of n values) divided by its sum, in place. */
SKD_CLONES
static void normalise_rows(float *E, Py_ssize_t n_rows, Py_ssize_t n)
{
    for (Py_ssize_t row = 0; row < n_rows; row++) {
        normalise_row(E + row * n, n);
    }
}

/* softmax.py's softmax of every row of E (n_rows of n values), in place: each
 * row shifted by its maximum and exponentiated (exp_shifted, `variant`), then
 * divided by its sum (normalise_row), while it is in L1. */
SKD_CLONES
static void softmax_rows(float *E, Py_ssize_t n_rows, Py_ssize_t n, int variant, int portable)
{
    for (Py_ssize_t row = 0; row < n_rows; row++) {
        float *a = E + row * n;
        exp_shifted(a, n, row_max(a, n), variant, portable);
        normalise_row(a, n);
    }
}

/* bq[first..last] += a[first..last] */
SKD_INLINE void add_window(const float *restrict a, Py_ssize_t first, Py_ssize_t last,
                           float *restrict bq)
{
    for (Py_ssize_t i = first; i <= last; i++) {
        bq[i] += a[i];
    }
}

/* The window [best - r, best + r] of n places, clipped to the route. */
SKD_INLINE void window(Py_ssize_t best, Py_ssize_t r, Py_ssize_t n, Py_ssize_t *first,
                       Py_ssize_t *last)
{
    *first = best - r > 0 ? best - r : 0;
    *last = best + r < n - 1 ? best + r : n - 1;
}

/* normalise_row, then the window of its first argmax added into bq, in one
 * pass over the row after the sum's (the row's softmax and vote while it is
 * in L1). The argmax is found before the divisions: a division by t > 0 is
 * monotone, so the largest quotient is q = peak / t, and a value v gives q
 * only if v >= peak (1 - 2^-22) (v / t rounds to q only within an ulp of
 * it); the first such v whose quotient is q is numpy's argmax of the divided
 * row. Rows where this reasoning needs care (a NaN, a negative value, a peak
 * of 0 or below the normal floats, an infinite sum) take normalise_row and
 * row_argmax. Returns nothing; the bits are those of normalise_row, then
 * row_argmax and the window's additions. Without `keep`, only the window's
 * values are divided (the row is scratch: its other values stay as they
 * were, one division each saved). */
#define SCAN 16

SKD_INLINE void normalise_vote_row(float *a, Py_ssize_t n, Py_ssize_t r, int keep, float *bq)
{
    float total = pairwise_sum(a, n);
    /* nonnegative floats, NaN excluded, sort as their bits do: the largest
     * bits are the peak's, and above those of +inf where a value is negative
     * (-0 included) or NaN */
    uint32_t top = 0;
    for (Py_ssize_t i = 0; i < n; i++) {
        uint32_t u;
        memcpy(&u, a + i, sizeof u);
        top = u > top ? u : top;
    }
    float peak;
    memcpy(&peak, &top, sizeof peak);
    Py_ssize_t first, last;
    if (!(top <= 0x7f800000u && peak >= FLT_MIN && total <= FLT_MAX)) {
        divide(a, 0, n, total);
        window(row_argmax(a, n), r, n, &first, &last);
        add_window(a, first, last, bq);
        return;
    }
    float q = peak / total, near = peak * (1.0f - 0x1p-22f);
    /* the first value near the peak, SCAN values at a time (the largest
     * bits of SCAN values: nonnegative floats, so v >= near as bits; a max
     * the compiler vectorises), then one by one */
    uint32_t near_bits;
    memcpy(&near_bits, &near, sizeof near_bits);
    Py_ssize_t best = 0;
    for (; best + SCAN <= n; best += SCAN) {
        uint32_t most = 0;
        for (int k = 0; k < SCAN; k++) {
            uint32_t u;
            memcpy(&u, a + best + k, sizeof u);
            most = u > most ? u : most;
        }
        if (most >= near_bits) {
            break;
        }
    }
    while (!(a[best] >= near && a[best] / total == q)) {
        best++; /* ends: the peak itself gives q */
    }
    window(best, r, n, &first, &last);
    if (keep) {
        divide(a, 0, first, total);
        divide(a, last + 1, n, total);
    }
    for (Py_ssize_t i = first; i <= last; i++) {
        a[i] /= total;
        bq[i] += a[i];
    }
}

/* block[q, :] += s[d, q, :] inside [best_d - r, best_d + r] for every member d
 * of `scores` (n_members x n_queries x n_places), member after member; best_d
 * = first argmax of s[d, q, :], as numpy's (a NaN counts as the maximum).
 * The caller zeroes `block` at the start of a block of members and adds it
 * to the total at its end, so that the float additions are those of
 * skdroso._core.kernels._range_vote_numpy, in its order. With `normalise`,
 * each row s[d, q, :] first becomes s / sum(s) in place (numpy's pairwise
 * sum, then one division per value): the last step of softmax.py's softmax,
 * fused with the vote (normalise_vote_row; `normalise` 2: the rows are
 * scratch, only their windows divided); with `exp_variant` too, each row
 * holds logits, shifted by its maximum and exponentiated first (exp_shifted:
 * shift_rows and numpy's exp), the whole softmax of a row while it is in L1. */
SKD_CLONES
static void vote_members(float *scores, Py_ssize_t n_members, Py_ssize_t n_queries,
                         Py_ssize_t n_places, Py_ssize_t r, int normalise, int exp_variant,
                         int portable, float *block)
{
    for (Py_ssize_t d = 0; d < n_members; d++) {
        for (Py_ssize_t q = 0; q < n_queries; q++) {
            float *sd = scores + (d * n_queries + q) * n_places;
            float *bq = block + q * n_places;
            if (normalise) {
                if (exp_variant) {
                    exp_shifted(sd, n_places, row_max(sd, n_places), exp_variant, portable);
                }
                normalise_vote_row(sd, n_places, r, normalise == 1, bq);
                continue;
            }
            Py_ssize_t first, last;
            window(row_argmax(sd, n_places), r, n_places, &first, &last);
            add_window(sd, first, last, bq);
        }
    }
}

/* ---- One frame's vote, one call ----
 *
 * A thread that votes half of a frame's members in several calls returns to
 * the interpreter between them, and where the other thread holds the GIL
 * then, it waits for it and for the wake-up of a sleeping core (tens of
 * microseconds each time on a virtual machine): measured on AMD's Zen 3 (2
 * cores), the helper thread's half took 0.70 ms against 0.50 for the
 * caller's and 0.47 alone. frame_vote runs the same functions in the same
 * order as those calls, with the GIL released once. */

/* The scratch of frame_vote: the activations, top_k's keys, the codes, the
 * scores, and the row kernels' own scratch (logits_stream's, or logits16's
 * offsets and counts). */
typedef struct {
    float *F;
    uint32_t *keys;
    uint8_t *codes;
    float *scores;
    const int8_t **rows;
    Py_ssize_t *starts;
    int16_t *acc;
    const int8_t *zeros;
    Py_ssize_t *offsets;
} FrameScratch;

/* Members [lo, hi) of a stack scored for one frame x (their neurons from
 * `first` in the activations of the groups of `lanes`, which start at member
 * 0's; W, scale and bias those of member 0 on): project_one of their groups
 * into F, top_k into codes, the logits of the int16 row kernel the caller
 * names (`stream`: logits_stream, else logits16) into scores, each array
 * indexed from member 0, with the row kernels' scratch of `s` (its keys,
 * rows, starts, acc, zeros and offsets). The calls skdroso._core.kernels
 * makes for one frame, member by member the same bits whichever members a
 * call takes. Returns 0, or -1 (nothing encoded) where an activation is not
 * finite. */
static int frame_score(const float *x, Py_ssize_t n_features, const uint16_t *lanes, Py_ssize_t c,
                       Py_ssize_t first, Py_ssize_t lo, Py_ssize_t hi, Py_ssize_t n_neurons,
                       Py_ssize_t k, const int8_t *W, Py_ssize_t n_classes, Py_ssize_t stride,
                       const float *scale, const float *bias, int stream, FrameScratch *s,
                       float *F, uint8_t *codes, float *scores)
{
    /* the groups that hold the members' neurons */
    Py_ssize_t n0 = first + lo * n_neurons, n1 = first + hi * n_neurons;
    Py_ssize_t g0 = n0 / LANES, g1 = (n1 + LANES - 1) / LANES;
    project_one(x, 1, n_features, lanes + g0 * c * LANES, c, g1 - g0, FRAME_AUTO, F + g0 * LANES);
    Py_ssize_t n = hi - lo;
    const float *Fm = F + n0;
    for (Py_ssize_t i = 0; i < n * n_neurons; i++) {
        if (!isfinite(Fm[i])) {
            return -1;
        }
    }
    uint8_t *cm = codes + lo * n_neurons;
    top_k(Fm, n, n_neurons, k, s->keys, 0, cm);
    const int8_t *Wm = W + lo * n_neurons * stride;
    float *out = scores + lo * n_classes;
    if (stream) {
        logits_stream(Wm, n, n_neurons, n_classes, stride, cm, 1, scale + lo,
                      bias + lo * n_classes, 0, s->rows, s->starts, s->acc, s->zeros, out);
    } else {
        logits16(Wm, n, n_neurons, n_classes, stride, cm, 1, scale + lo, bias + lo * n_classes,
                 s->offsets, s->offsets + n_neurons, out);
    }
    return 0;
}

/* The votes of members [lo, hi) (their logits in rows lo to hi - 1 of
 * `scores`, normalised in place) into the blocks of `per_block` members
 * counted from member 0 (row b of `blocks` for members b * per_block on):
 * vote_members with the exp, a block at a time; a block that starts here is
 * zeroed first, one begun before (lo inside it) is added to, so that a block
 * voted in two calls, the earlier members first, gets the additions of one. */
static void vote_blocks(float *scores, Py_ssize_t lo, Py_ssize_t hi, Py_ssize_t n_classes,
                        Py_ssize_t r, Py_ssize_t per_block, int exp_variant, float *blocks)
{
    while (lo < hi) {
        Py_ssize_t b = lo / per_block, end = (b + 1) * per_block < hi ? (b + 1) * per_block : hi;
        float *block = blocks + b * n_classes;
        if (lo % per_block == 0) {
            memset(block, 0, (size_t)n_classes * sizeof *block);
        }
        vote_members(scores + lo * n_classes, end - lo, 1, n_classes, r, 2, exp_variant, 0, block);
        lo = end;
    }
}

/* The vote of one frame x by members [0, n_members) of a stack (frame_score's
 * arguments; s its scratch): frame_score of every member, then vote_blocks
 * of all but the first `defer`, whose logits go to `pending` instead, for
 * the thread that adds them to a block another thread started; the blocks
 * start after them. Returns 0, or -1 (nothing voted) where an activation is
 * not finite. */
static int frame_vote(const float *x, Py_ssize_t n_features, const uint16_t *lanes, Py_ssize_t c,
                      Py_ssize_t first, Py_ssize_t n_members, Py_ssize_t n_neurons, Py_ssize_t k,
                      const int8_t *W, Py_ssize_t n_classes, Py_ssize_t stride, const float *scale,
                      const float *bias, Py_ssize_t r, Py_ssize_t per_block, int exp_variant,
                      int stream, Py_ssize_t defer, FrameScratch *s, float *pending, float *blocks)
{
    if (frame_score(x, n_features, lanes, c, first, 0, n_members, n_neurons, k, W, n_classes,
                    stride, scale, bias, stream, s, s->F, s->codes, s->scores) < 0) {
        return -1;
    }
    if (defer > 0) {
        memcpy(pending, s->scores, (size_t)(defer * n_classes) * sizeof *pending);
    }
    vote_blocks(s->scores + defer * n_classes, 0, n_members - defer, n_classes, r, per_block,
                exp_variant, blocks);
    return 0;
}

/* SplitMix64's constants, as the caller passes them: the increment applied
 * to a seed, the finaliser's two multipliers and its three shifts. */
typedef struct {
    uint64_t golden, mul1, mul2;
    unsigned shift1, shift2, shift3;
} SplitMix64;

/* SplitMix64 finaliser (wrapping uint64 arithmetic), as skdroso._core.kernels.splitmix64 */
static inline uint64_t splitmix64(const SplitMix64 *k, uint64_t z)
{
    z = (z ^ (z >> k->shift1)) * k->mul1;
    z = (z ^ (z >> k->shift2)) * k->mul2;
    return z ^ (z >> k->shift3);
}

/* out[r, n, :] = the c distinct pixels of neuron n of seed r, ascending; `taken`
 * holds n_features zero bytes and is left zeroed. */
static void floyd_indices(const SplitMix64 *k, const uint64_t *seeds, Py_ssize_t n_seeds,
                          Py_ssize_t n_neurons, Py_ssize_t n_features, Py_ssize_t c,
                          uint8_t *taken, int32_t *out)
{
    /* sorting by a scan of the taken pixels costs n_features per neuron,
     * insertion sort about c * c / 4: take the cheaper */
    int scan = (double)n_features <= (double)c * (double)c / 4.0;
    for (Py_ssize_t r = 0; r < n_seeds; r++) {
        uint64_t root = splitmix64(k, seeds[r] ^ k->golden);
        for (Py_ssize_t n = 0; n < n_neurons; n++) {
            int32_t *picks = out + (r * n_neurons + n) * c;
            uint64_t base = root + (uint64_t)n * (uint64_t)c;
            for (Py_ssize_t step = 0; step < c; step++) {
                uint64_t j = (uint64_t)(n_features - c + step);
                uint64_t h = splitmix64(k, base + (uint64_t)step) >> 32;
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

/* ---- Training products on binary codes (the method of the Four Russians) ----
 *
 * out[i, c] = sum over k < n_bits of B[i, k] * D[k, c] (+ bias[c]) for a binary
 * B packed 8 bits a byte (bit t of byte q is column 8 q + t, as numpy's
 * packbits(bitorder="little")), without multiplications. The trainer's
 * logits are B = the codes, D = W; its gradient B = the codes transposed,
 * D = the gradient with respect to the logits (skdroso/_core/kernels.py,
 * binary_product).
 *
 * The columns of B are read in groups of 4 (group g: the low nibble of byte
 * g / 2 for g even, the high one for g odd). For each group g, the 16 subset
 * sums of the rows D[4 g .. 4 g + 3] are built by the highest bit: T_g[0] = 0,
 * T_g[v] = T_g[v - 2^t] + D[4 g + t] for 2^t <= v < 2^(t+1) (missing rows
 * count as 0); then out[i] = (0 + T_0[nibble_0(i)] + T_1[nibble_1(i)] + ...)
 * + bias, the groups in order (with `accumulate`, from 0 + out instead of 0).
 * These float32 additions, in this order, are the
 * whole arithmetic, elementwise in the columns c: the AVX-512 loop (16
 * columns a vector), the portable loop and the numpy reference
 * (_binary_product_numpy) give the same bits, on every machine and for any
 * number of threads. The columns are taken LANES16 at a time and the groups
 * GROUP_CHUNK at a time, so that a chunk's tables (32 KB) stay in L1 while
 * every row looks them up; a row's partial sum is kept in `out` between
 * chunks. */

#define GROUP_BITS 4
#define GROUP_VALUES (1 << GROUP_BITS)
#define LANES16 16
#define GROUP_CHUNK 32
/* rows whose sums the AVX-512 loop advances side by side */
#define ROW_WAYS 4

/* The lookups of rows i = ROW_WAYS q + s (s < ROW_WAYS) in group g:
 * offsets[(q * n_groups + g) * ROW_WAYS + s] = the byte offset of the table row
 * ((g % chunk) * GROUP_VALUES + nibble g of row i) * LANES16 floats
 * (0 for the rows past n_rows of the last block); `chunk` is the groups
 * whose tables a loop holds at once (GROUP_CHUNK, or AVX2_GROUP_CHUNK). */
#define TABLE_ROW_BYTES ((uint32_t)(LANES16 * sizeof(float)))

static void nibble_offsets(const uint8_t *B, Py_ssize_t n_rows, Py_ssize_t n_bytes,
                           Py_ssize_t n_groups, Py_ssize_t chunk, uint32_t *offsets)
{
    Py_ssize_t n_blocks = (n_rows + ROW_WAYS - 1) / ROW_WAYS;
    for (Py_ssize_t q = 0; q < n_blocks; q++) {
        for (Py_ssize_t g = 0; g < n_groups; g++) {
            for (Py_ssize_t s = 0; s < ROW_WAYS; s++) {
                Py_ssize_t i = q * ROW_WAYS + s;
                uint32_t nibble = i < n_rows ? (B[i * n_bytes + g / 2] >> (4 * (g % 2))) & 15 : 0;
                offsets[(q * n_groups + g) * ROW_WAYS + s] =
                    ((uint32_t)(g % chunk) * GROUP_VALUES + nibble) * TABLE_ROW_BYTES;
            }
        }
    }
}

/* the portable loop: one column at a time (tables of one float an entry) */
static void binary_product_portable(const uint32_t *offsets, Py_ssize_t n_rows,
                                    Py_ssize_t n_groups, const float *D, const float *row_scale,
                                    Py_ssize_t n_bits, Py_ssize_t n_out, const float *bias,
                                    int accumulate, float *tables, float *out)
{
    for (Py_ssize_t c = 0; c < n_out; c++) {
        for (Py_ssize_t g0 = 0; g0 < n_groups; g0 += GROUP_CHUNK) {
            Py_ssize_t g1 = g0 + GROUP_CHUNK < n_groups ? g0 + GROUP_CHUNK : n_groups;
            for (Py_ssize_t g = g0; g < g1; g++) {
                float *T = tables + (g - g0) * GROUP_VALUES;
                T[0] = 0.0f;
                for (int t = 0; t < GROUP_BITS; t++) {
                    Py_ssize_t k = g * GROUP_BITS + t;
                    float w = k >= n_bits ? 0.0f
                              : row_scale == NULL ? D[k * n_out + c]
                                                  : D[k * n_out + c] * row_scale[k];
                    for (int v = 1 << t; v < 2 << t; v++) {
                        T[v] = T[v - (1 << t)] + w;
                    }
                }
            }
            for (Py_ssize_t i = 0; i < n_rows; i++) {
                const uint32_t *o = offsets + (i / ROW_WAYS) * n_groups * ROW_WAYS + i % ROW_WAYS;
                float acc = g0 > 0 ? out[i * n_out + c]
                                   : accumulate ? 0.0f + out[i * n_out + c] : 0.0f;
                for (Py_ssize_t g = g0; g < g1; g++) {
                    acc += tables[o[g * ROW_WAYS] / TABLE_ROW_BYTES];
                }
                out[i * n_out + c] = g1 == n_groups && bias != NULL ? acc + bias[c] : acc;
            }
        }
    }
}

#if defined(__GNUC__) && defined(__x86_64__) && (defined(__linux__) || defined(__APPLE__))
#include <immintrin.h>
#define SKD_AVX512_PRODUCT 1

/* the same additions, 16 columns a vector (masked at the last columns),
 * ROW_WAYS rows side by side */
__attribute__((target("avx512f")))
static void binary_product_avx512(const uint32_t *offsets, Py_ssize_t n_rows,
                                  Py_ssize_t n_groups, const float *D, const float *row_scale,
                                  Py_ssize_t n_bits, Py_ssize_t n_out, const float *bias,
                                  int accumulate, float *tables, float *out)
{
    Py_ssize_t n_blocks = (n_rows + ROW_WAYS - 1) / ROW_WAYS;
    const char *base = (const char *)tables;
    for (Py_ssize_t c0 = 0; c0 < n_out; c0 += LANES16) {
        Py_ssize_t left = n_out - c0;
        __mmask16 lanes = left >= LANES16 ? (__mmask16)0xFFFF : (__mmask16)((1u << left) - 1);
        __m512 b = bias == NULL ? _mm512_setzero_ps() : _mm512_maskz_loadu_ps(lanes, bias + c0);
        for (Py_ssize_t g0 = 0; g0 < n_groups; g0 += GROUP_CHUNK) {
            Py_ssize_t g1 = g0 + GROUP_CHUNK < n_groups ? g0 + GROUP_CHUNK : n_groups;
            int first = g0 == 0, last = g1 == n_groups;
            for (Py_ssize_t g = g0; g < g1; g++) {
                float *T = tables + (g - g0) * GROUP_VALUES * LANES16;
                _mm512_storeu_ps(T, _mm512_setzero_ps());
                for (int t = 0; t < GROUP_BITS; t++) {
                    Py_ssize_t k = g * GROUP_BITS + t;
                    __m512 w = k < n_bits ? _mm512_maskz_loadu_ps(lanes, D + k * n_out + c0)
                                          : _mm512_setzero_ps();
                    if (row_scale != NULL && k < n_bits) {
                        w = _mm512_mul_ps(w, _mm512_set1_ps(row_scale[k]));
                    }
                    for (int v = 1 << t; v < 2 << t; v++) {
                        __m512 from = _mm512_loadu_ps(T + (v - (1 << t)) * LANES16);
                        _mm512_storeu_ps(T + v * LANES16, _mm512_add_ps(from, w));
                    }
                }
            }
            for (Py_ssize_t q = 0; q < n_blocks; q++) {
                Py_ssize_t rows = n_rows - q * ROW_WAYS < ROW_WAYS ? n_rows - q * ROW_WAYS
                                                                   : ROW_WAYS;
                float *z = out + q * ROW_WAYS * n_out + c0;
                __m512 acc[ROW_WAYS];
                for (int s = 0; s < ROW_WAYS; s++) {
                    acc[s] = (first && !accumulate) || s >= rows
                                 ? _mm512_setzero_ps()
                                 : _mm512_maskz_loadu_ps(lanes, z + s * n_out);
                    if (first && accumulate) {
                        acc[s] = _mm512_add_ps(_mm512_setzero_ps(), acc[s]);
                    }
                }
                const uint32_t *o = offsets + (q * n_groups + g0) * ROW_WAYS;
                for (Py_ssize_t g = g0; g < g1; g++) {
                    for (int s = 0; s < ROW_WAYS; s++) {
                        acc[s] = _mm512_add_ps(acc[s], _mm512_loadu_ps(base + o[s]));
                    }
                    o += ROW_WAYS;
                }
                for (int s = 0; s < rows; s++) {
                    __m512 sum = last && bias != NULL ? _mm512_add_ps(acc[s], b) : acc[s];
                    _mm512_mask_storeu_ps(z + s * n_out, lanes, sum);
                }
            }
        }
    }
}

#define SKD_AVX2_PRODUCT 1
#endif
#ifndef AVX2_GROUP_CHUNK /* (-D for experiments) */
#define AVX2_GROUP_CHUNK 32
#endif
#ifndef AVX2_VECTORS /* vectors of 8 columns in a table row of the AVX2 loop */
#define AVX2_VECTORS 2
#endif
#ifndef AVX2_ROWS /* rows whose sums the AVX2 loop advances side by side */
#define AVX2_ROWS 4
#endif
#ifndef AVX2_PREFETCH /* groups ahead whose rows of D the AVX2 loop's tables prefetch */
#define AVX2_PREFETCH 16
#endif
#ifndef AVX2_WHOLE_GROUPS /* up to this many groups, the AVX2 loop takes all in one chunk */
#define AVX2_WHOLE_GROUPS 48
#endif
#define AVX2_COLUMNS (8 * AVX2_VECTORS)
#define AVX2_ROW_BYTES ((uint32_t)(AVX2_COLUMNS * sizeof(float)))
/* the groups whose tables the scratch of binary_product holds */
#define AVX2_MAX_CHUNK (AVX2_GROUP_CHUNK > AVX2_WHOLE_GROUPS ? AVX2_GROUP_CHUNK : AVX2_WHOLE_GROUPS)
#define TABLE_GROUPS (GROUP_CHUNK > AVX2_MAX_CHUNK * AVX2_VECTORS / 2 ? GROUP_CHUNK \
                      : AVX2_MAX_CHUNK * AVX2_VECTORS / 2)
#if defined(SKD_AVX2_PRODUCT)
/* The same additions with AVX2: a table row's AVX2_COLUMNS (16) columns in
 * AVX2_VECTORS vectors of 8 (masked at the last columns only: masked stores
 * are slow on AMD's cores), AVX2_ROWS rows side by side (8 sums in flight),
 * the tables of AVX2_GROUP_CHUNK groups at a time (all of them up to
 * AVX2_WHOLE_GROUPS); each row's nibbles are
 * shifted out of 64-bit words of its packed codes (rows_B: the rows padded
 * with zeros to `stride` bytes, a multiple of 8, and to whole blocks of
 * AVX2_ROWS rows). On the AMD EPYC (Zen 3) of docs/results.rst, the plain
 * stores halved the time; whole blocks inside the columns run with their
 * sums in registers and a word's 16 groups unrolled (avx2_block_sums, about
 * 0.9 times the time of the general block's); prefetching the rows of D 16
 * groups ahead made the gradient's tables (D = the 4 MB of probabilities,
 * read 16 columns at a time) about 0.8 times as slow as before, as fast as
 * with D in cache; chunks of 32 groups (32 KB of tables) measured
 * 0.85 times the gradient's time of chunks of 16 (64 the same as 32, 8
 * slower); 32 columns a table row on 2 or 3 rows, the nibbles read as
 * offsets (the other loops' layout) measured the same or slower, alternating
 * in one process. */
#if AVX2_GROUP_CHUNK % 16 != 0
#error "the AVX2 loop reads the nibbles of 16 groups a word: chunks of whole words"
#endif
/* acc[s] += the table rows of the next `n` groups (tables from T) of row s,
 * whose nibbles word[s] holds (shifted out), the groups in order */
__attribute__((target("avx2"))) SKD_INLINE void
avx2_word_sums(uint64_t *word, const char *T, Py_ssize_t n, __m256 acc[AVX2_ROWS][AVX2_VECTORS])
{
    for (Py_ssize_t g = 0; g < n; g++) {
        for (int s = 0; s < AVX2_ROWS; s++) {
            const float *row = (const float *)(T + (word[s] & 15) * AVX2_ROW_BYTES);
            word[s] >>= 4;
            for (int u = 0; u < AVX2_VECTORS; u++) {
                acc[s][u] = _mm256_add_ps(acc[s][u], _mm256_loadu_ps(row + 8 * u));
            }
        }
        T += GROUP_VALUES * AVX2_ROW_BYTES;
    }
}

#if AVX2_ROWS == 4 && AVX2_VECTORS == 2
/* avx2_word_sums of a whole word's 16 groups, in inline assembly: the byte
 * offset of group g's table row (nibble g times AVX2_ROW_BYTES, 64) is the
 * word rotated so that nibble g lands at bit 6 (BMI2's rorx, which leaves the
 * word as it is; binary_product_avx2_available checks for BMI2), masked; then
 * the row's two vectors are added to the row's sums (the same additions, in
 * the same order). Two scalar operations a lookup instead of four (mov, shr,
 * and, shl), and no spills: written in C with rotations, GCC computed every
 * group's offsets first and kept them on the stack (1.1 to 1.9 times slower).
 * In a C harness (tables in L1) 4.5 cycles a group of 4 rows against 5.7 for
 * the C loop; the 8 additions need 4 on Zen 3's two adders. */
#define AVX2_LOOKUP(S, G)                                                                   \
    __asm__("rorx %[r], %[w], %[t]\n\t"                                                     \
            "and %[m], %k[t]\n\t"                                                           \
            "vaddps %c[d](%[T],%[t]), %[a0], %[a0]\n\t"                                     \
            "vaddps %c[d2](%[T],%[t]), %[a1], %[a1]"                                        \
            : [a0] "+x"(acc[S][0]), [a1] "+x"(acc[S][1]), [t] "=&r"(t)                      \
            : [w] "r"(word[S]), [T] "r"(T), [tab] "m"(*(const Word16Tables *)T),            \
              [r] "i"((4 * (G) - 6) & 63), [m] "i"((GROUP_VALUES - 1) << 6),                \
              [d] "i"((G) * GROUP_VALUES * 64), [d2] "i"((G) * GROUP_VALUES * 64 + 32)      \
            : "cc")
#define AVX2_GROUP(G) AVX2_LOOKUP(0, G); AVX2_LOOKUP(1, G); AVX2_LOOKUP(2, G); AVX2_LOOKUP(3, G)
/* what the assembly reads: the tables of 16 groups */
typedef struct {
    char bytes[16 * GROUP_VALUES * 64];
} Word16Tables;

__attribute__((target("avx2"))) SKD_INLINE void
avx2_word16_sums(const uint64_t *word, const char *T, __m256 acc[AVX2_ROWS][AVX2_VECTORS])
{
    uint64_t t;
    AVX2_GROUP(0); AVX2_GROUP(1); AVX2_GROUP(2); AVX2_GROUP(3);
    AVX2_GROUP(4); AVX2_GROUP(5); AVX2_GROUP(6); AVX2_GROUP(7);
    AVX2_GROUP(8); AVX2_GROUP(9); AVX2_GROUP(10); AVX2_GROUP(11);
    AVX2_GROUP(12); AVX2_GROUP(13); AVX2_GROUP(14); AVX2_GROUP(15);
}
#define SKD_AVX2_WORD16 1
#endif

/* The 16 subset sums of one group's rows w[0..3] (8 columns of them) into
 * the table rows at T (AVX2_COLUMNS floats apart), by the highest bit as
 * everywhere (e[v] = e[v - 2^t] + w[t]), the sums kept in registers and
 * stored, not read back from the table (0.97 to 0.99 times the gradient's
 * time of the loop that read them back, in three alternations) */
__attribute__((target("avx2"))) SKD_INLINE void avx2_group_table(float *T, const __m256 *w)
{
    __m256 e[GROUP_VALUES];
    e[0] = _mm256_setzero_ps();
    _mm256_storeu_ps(T, e[0]);
#pragma GCC unroll 4
    for (int t = 0; t < GROUP_BITS; t++) {
#pragma GCC unroll 8
        for (int v = 1 << t; v < 2 << t; v++) {
            e[v] = _mm256_add_ps(e[v - (1 << t)], w[t]);
            _mm256_storeu_ps(T + v * AVX2_COLUMNS, e[v]);
        }
    }
}

/* The table of a group whose 4 rows of D (at d, n_out floats apart) and
 * AVX2_COLUMNS columns are all inside, each row multiplied by its scale
 * (scale[t], or none where NULL) */
__attribute__((target("avx2"))) SKD_INLINE void
avx2_whole_group_table(float *T, const float *d, Py_ssize_t n_out, const float *scale)
{
    for (int u = 0; u < AVX2_VECTORS; u++) {
        __m256 w[GROUP_BITS];
        for (int t = 0; t < GROUP_BITS; t++) {
            w[t] = _mm256_loadu_ps(d + t * n_out + 8 * u);
            if (scale != NULL) {
                w[t] = _mm256_mul_ps(w[t], _mm256_set1_ps(scale[t]));
            }
        }
        avx2_group_table(T + 8 * u, w);
    }
}

/* One block of the AVX2 loop (below): rows q AVX2_ROWS + s (s < `rows`) of
 * `out` at z, columns c0.. (`full`: all AVX2_COLUMNS inside, else `lanes`),
 * continued over the `n_chunk` groups of one chunk, whose tables start at
 * `base` and whose nibbles start at `codes` (the rows `stride` bytes apart).
 * Inlined twice: for whole blocks inside the columns (constants, so that the
 * sums stay in registers and the words' 16 groups unroll) and for the rest. */
__attribute__((target("avx2"))) SKD_INLINE void
avx2_block_sums(const uint8_t *codes, Py_ssize_t stride, Py_ssize_t n_chunk, const char *base,
                Py_ssize_t rows, int full, const __m256i *lanes, int first, int last,
                int accumulate, int has_bias, const __m256 *b, Py_ssize_t n_out, float *z)
{
    const __m256 zero = _mm256_setzero_ps();
    __m256 acc[AVX2_ROWS][AVX2_VECTORS];
    for (int s = 0; s < AVX2_ROWS; s++) {
        for (int u = 0; u < AVX2_VECTORS; u++) {
            const float *zu = z + s * n_out + 8 * u;
            acc[s][u] = (first && !accumulate) || s >= rows ? zero
                        : full ? _mm256_loadu_ps(zu)
                               : _mm256_maskload_ps(zu, lanes[u]);
            if (first && accumulate && s < rows) { /* from 0 + out */
                acc[s][u] = _mm256_add_ps(zero, acc[s][u]);
            }
        }
    }
    /* the nibbles of 16 groups in a 64-bit word of each row, shifted out */
    const char *T = base;
    for (Py_ssize_t w0 = 0; w0 < n_chunk; w0 += 16) {
        uint64_t word[AVX2_ROWS];
        for (int s = 0; s < AVX2_ROWS; s++) {
            memcpy(&word[s], codes + s * stride + w0 / 2, sizeof(uint64_t));
        }
        /* a whole word's 16 groups (a constant count, unrolled), or the last ones */
        Py_ssize_t n_word = n_chunk - w0 >= 16 ? 16 : n_chunk - w0;
        if (n_word == 16) {
#ifdef SKD_AVX2_WORD16
            avx2_word16_sums(word, T, acc);
#else
            avx2_word_sums(word, T, 16, acc);
#endif
        } else {
            avx2_word_sums(word, T, n_word, acc);
        }
        T += 16 * GROUP_VALUES * AVX2_ROW_BYTES;
    }
    for (int s = 0; s < rows; s++) {
        for (int u = 0; u < AVX2_VECTORS; u++) {
            __m256 sum = last && has_bias ? _mm256_add_ps(acc[s][u], b[u]) : acc[s][u];
            /* masked stores only at the last columns (slow on AMD's cores) */
            if (full) {
                _mm256_storeu_ps(z + s * n_out + 8 * u, sum);
            } else {
                _mm256_maskstore_ps(z + s * n_out + 8 * u, lanes[u], sum);
            }
        }
    }
}

__attribute__((target("avx2")))
static void binary_product_avx2(const uint8_t *rows_B, Py_ssize_t stride, Py_ssize_t n_rows,
                                Py_ssize_t n_groups, const float *D, const float *row_scale,
                                Py_ssize_t n_bits, Py_ssize_t n_out, const float *bias,
                                int accumulate, float *tables, float *out)
{
    Py_ssize_t n_blocks = (n_rows + AVX2_ROWS - 1) / AVX2_ROWS;
    const char *base = (const char *)tables;
    const __m256i index = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    const __m256 zero = _mm256_setzero_ps();
    /* the trainer's logits (48 groups for 192 neurons) in one chunk: their
     * tables (48 KB) are larger than Zen 3's L1, but the partial sums of the
     * 1000 rows are not stored and loaded again between chunks (0.93 times
     * the time of chunks of 32, separate processes); the gradient's 250
     * groups in chunks of AVX2_GROUP_CHUNK (32 KB of tables) */
    Py_ssize_t chunk = n_groups <= AVX2_WHOLE_GROUPS ? n_groups : AVX2_GROUP_CHUNK;
    for (Py_ssize_t c0 = 0; c0 < n_out; c0 += AVX2_COLUMNS) {
        Py_ssize_t left = n_out - c0;
        int full = left >= AVX2_COLUMNS;
        /* the lanes of each vector inside the columns (all ones: kept) */
        __m256i lanes[AVX2_VECTORS];
        __m256 b[AVX2_VECTORS];
        for (int u = 0; u < AVX2_VECTORS; u++) {
            Py_ssize_t in = left - 8 * u;
            lanes[u] = _mm256_cmpgt_epi32(_mm256_set1_epi32((int)(in > 8 ? 8 : in < 0 ? 0 : in)),
                                          index);
            b[u] = bias == NULL ? zero : _mm256_maskload_ps(bias + c0 + 8 * u, lanes[u]);
        }
        for (Py_ssize_t g0 = 0; g0 < n_groups; g0 += chunk) {
            Py_ssize_t g1 = g0 + chunk < n_groups ? g0 + chunk : n_groups;
            int first = g0 == 0, last = g1 == n_groups;
            for (Py_ssize_t g = g0; g < g1; g++) {
                float *T = tables + (g - g0) * GROUP_VALUES * AVX2_COLUMNS;
                /* the rows of D of the group AVX2_PREFETCH groups ahead, asked for
                 * now: they lie n_out floats apart, and waited on otherwise;
                 * past the last group, the first groups of the next columns */
                Py_ssize_t ahead = (g + AVX2_PREFETCH) * GROUP_BITS, next = c0;
                if (ahead >= n_groups * GROUP_BITS) {
                    ahead -= n_groups * GROUP_BITS;
                    next += AVX2_COLUMNS;
                }
                if (next + AVX2_COLUMNS <= n_out && ahead + GROUP_BITS <= n_bits) {
                    for (int t = 0; t < GROUP_BITS; t++) {
                        const char *d = (const char *)(D + (ahead + t) * n_out + next);
                        _mm_prefetch(d, _MM_HINT_T0);
                        _mm_prefetch(d + AVX2_ROW_BYTES - sizeof(float), _MM_HINT_T0);
                    }
                }
                if (full && (g + 1) * GROUP_BITS <= n_bits) {
                    /* (the rows and columns all inside: no branch between them) */
                    const float *d = D + g * GROUP_BITS * n_out + c0;
                    if (row_scale == NULL) {
                        avx2_whole_group_table(T, d, n_out, NULL);
                    } else {
                        avx2_whole_group_table(T, d, n_out, row_scale + g * GROUP_BITS);
                    }
                    continue;
                }
                for (int u = 0; u < AVX2_VECTORS; u++) {
                    __m256 w[GROUP_BITS];
                    for (int t = 0; t < GROUP_BITS; t++) {
                        Py_ssize_t k = g * GROUP_BITS + t;
                        const float *d = D + k * n_out + c0 + 8 * u;
                        w[t] = k >= n_bits ? zero
                               : full      ? _mm256_loadu_ps(d)
                                           : _mm256_maskload_ps(d, lanes[u]);
                        if (row_scale != NULL && k < n_bits) {
                            w[t] = _mm256_mul_ps(w[t], _mm256_set1_ps(row_scale[k]));
                        }
                    }
                    avx2_group_table(T + 8 * u, w);
                }
            }
            for (Py_ssize_t q = 0; q < n_blocks; q++) {
                Py_ssize_t rows = n_rows - q * AVX2_ROWS < AVX2_ROWS ? n_rows - q * AVX2_ROWS
                                                                     : AVX2_ROWS;
                const uint8_t *codes = rows_B + q * AVX2_ROWS * stride + g0 / 2;
                float *z = out + q * AVX2_ROWS * n_out + c0;
                if (full && rows == AVX2_ROWS) { /* the sums in registers */
                    avx2_block_sums(codes, stride, g1 - g0, base, AVX2_ROWS, 1, lanes, first,
                                    last, accumulate, bias != NULL, b, n_out, z);
                } else {
                    avx2_block_sums(codes, stride, g1 - g0, base, rows, full, lanes, first, last,
                                    accumulate, bias != NULL, b, n_out, z);
                }
            }
        }
    }
}
#endif

/* whether binary_product runs its AVX-512 loop on this machine */
static int binary_product_avx512_used(void)
{
#ifdef SKD_AVX512_PRODUCT
    return __builtin_cpu_supports("avx512f") != 0;
#else
    return 0;
#endif
}

/* whether this machine can run the AVX2 loop of binary_product (which runs
 * where the AVX-512 one does not) */
static int binary_product_avx2_available(void)
{
#ifdef SKD_AVX2_PRODUCT
    /* BMI2: the rorx of avx2_word16_sums (every AVX2 processor of Intel's and
     * AMD's has it) */
    return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("bmi2");
#else
    return 0;
#endif
}

/* The loops binary_product can be asked for (`loop`): the best this machine
 * runs (AVX-512, else AVX2, else portable), the portable one, or the AVX2 one
 * (the tests compare them; the caller checks that the AVX2 one is available).
 * PRODUCT_AVX512 is only what product_loop resolves the best one to. */
#define PRODUCT_BEST 0
#define PRODUCT_PORTABLE 1
#define PRODUCT_AVX2 2
#define PRODUCT_AVX512 3

/* the loop that runs for `loop` on this machine */
static int product_loop(int loop)
{
    if (loop != PRODUCT_BEST) {
        return loop;
    }
    return binary_product_avx512_used()   ? PRODUCT_AVX512
           : binary_product_avx2_available() ? PRODUCT_AVX2
                                             : PRODUCT_PORTABLE;
}

/* Bytes of the first scratch area of the loop `chosen` (see product_loop):
 * the offsets of the portable and AVX-512 loops (see nibble_offsets), or the
 * AVX2 loop's copy of B, its rows padded to whole 64-bit words and to whole
 * blocks of AVX2_ROWS rows; a multiple of 64. */
static Py_ssize_t code_scratch_bytes(int chosen, Py_ssize_t n_rows, Py_ssize_t n_bits)
{
    Py_ssize_t bytes;
    if (chosen == PRODUCT_AVX2) {
        bytes = (n_rows + AVX2_ROWS - 1) / AVX2_ROWS * AVX2_ROWS * ((n_bits + 63) / 64 * 8);
    } else {
        Py_ssize_t n_groups = (n_bits + GROUP_BITS - 1) / GROUP_BITS;
        bytes = (n_rows + ROW_WAYS - 1) / ROW_WAYS * ROW_WAYS * n_groups *
                (Py_ssize_t)sizeof(uint32_t);
    }
    return (bytes + 63) / 64 * 64;
}

/* out (n_rows x n_out) = B (n_rows x n_bits, packed) @ D (n_bits x n_out) + bias,
 * or with `accumulate` the sums continue from 0 + out (the partial sums of an
 * earlier call: a product over blocks of the bits); with `row_scale` (n_bits
 * floats, or NULL) row k of D is D[k] * row_scale[k], rounded to float32,
 * multiplied as the tables are built; `chosen` is the loop (product_loop's);
 * `codes` (code_scratch_bytes) and `tables` (TABLE_GROUPS * GROUP_VALUES *
 * LANES16 floats) are scratch */
static void binary_product(const uint8_t *B, Py_ssize_t n_rows, Py_ssize_t n_bits,
                           const float *D, const float *row_scale, Py_ssize_t n_out,
                           const float *bias, int accumulate, int chosen, void *codes,
                           float *tables, float *out)
{
    Py_ssize_t n_bytes = (n_bits + 7) / 8, n_groups = (n_bits + GROUP_BITS - 1) / GROUP_BITS;
#ifdef SKD_AVX512_PRODUCT
    if (chosen == PRODUCT_AVX512) {
        nibble_offsets(B, n_rows, n_bytes, n_groups, GROUP_CHUNK, codes);
        binary_product_avx512(codes, n_rows, n_groups, D, row_scale, n_bits, n_out, bias,
                              accumulate, tables, out);
        return;
    }
#endif
#ifdef SKD_AVX2_PRODUCT
    if (chosen == PRODUCT_AVX2) {
        /* the packed rows, each padded with zeros to whole 64-bit words, and
         * zero rows to whole blocks of AVX2_ROWS (the scratch is zeroed) */
        Py_ssize_t stride = (n_bytes + 7) / 8 * 8;
        uint8_t *rows_B = codes;
        for (Py_ssize_t i = 0; i < n_rows; i++) {
            memcpy(rows_B + i * stride, B + i * n_bytes, (size_t)n_bytes);
        }
        binary_product_avx2(rows_B, stride, n_rows, n_groups, D, row_scale, n_bits, n_out, bias,
                            accumulate, tables, out);
        return;
    }
#endif
    nibble_offsets(B, n_rows, n_bytes, n_groups, GROUP_CHUNK, codes);
    binary_product_portable(codes, n_rows, n_groups, D, row_scale, n_bits, n_out, bias,
                            accumulate, tables, out);
}

/* One Adam step of n float32 parameters in place, numpy's operations in
 * numpy's order and types (skdroso/_core/kernels.py, _adam_update_numpy):
 * with `minus` (or NULL), the gradient is first g = g - minus (the trainer's
 * target part, without a pass of its own); then
 * in float32, m = m * beta1, m = m + c1 * g, v = v * beta2, v = v + c2 * (g * g)
 * and d = sqrt(v) + eps; then, as numpy does with the float64 step, in
 * float64: p = (float)(p - step * m / d). Every operation is correctly
 * rounded in both (no FMA: -ffp-contract=off). One pass instead of numpy's
 * ten over the parameters (setup.py compiles with -fno-math-errno, so that
 * sqrtf is one instruction and the loop vectorises). */
SKD_CLONES_512
static void adam_update(float *restrict p, const float *restrict g,
                        const float *restrict minus, float *restrict m, float *restrict v,
                        Py_ssize_t n, float beta1, float c1, float beta2, float c2,
                        double step, float eps)
{
    for (Py_ssize_t i = 0; i < n; i++) {
        float gi = minus == NULL ? g[i] : g[i] - minus[i];
        float mi = m[i] * beta1;
        mi = mi + c1 * gi;
        float vi = v[i] * beta2;
        vi = vi + c2 * (gi * gi);
        m[i] = mi;
        v[i] = vi;
        float d = sqrtf(vi) + eps;
        p[i] = (float)((double)p[i] - step * (double)mi / (double)d);
    }
}

/* ---- The shift of the trainer's softmax ----
 *
 * peak[row] = max(A[row, :]) (numpy's max: row_max), with `floor` the larger
 * of it and floor[row] as numpy's maximum takes it (a NaN on either side, else
 * the second where neither is larger), plus 0 (a zero peak is +0), then
 * A[row, :] -= peak[row]: the
 * trainer's shift before numpy's exp (skdroso/_core/kernels.py,
 * _shift_rows_numpy), the max and the subtraction of a row while it is in
 * cache, in one call instead of numpy's three passes. With `exp_variant`,
 * each shifted row is also exponentiated (exp_shifted: numpy's exp) and
 * summed into total[row] (numpy's pairwise order: the trainer's
 * expd.sum(axis=1)), in the same pass. */
SKD_CLONES_512
static void shift_rows_peak(float *A, Py_ssize_t n_rows, Py_ssize_t n, const float *floor,
                            float *peak, int exp_variant, int portable, float *total)
{
    for (Py_ssize_t row = 0; row < n_rows; row++) {
        float *a = A + row * n;
        float p = row_max(a, n);
        if (floor != NULL) {
            float f = floor[row];
            p = isnan(p) ? p : isnan(f) ? f : p > f ? p : f;
        }
        /* a zero peak as +0, whichever zero the maxima found (numpy's order
         * of comparisons decides that, not the values) */
        p = p + 0.0f;
        peak[row] = p;
        if (exp_variant) {
            exp_shifted(a, n, p, exp_variant, portable);
            total[row] = pairwise_sum(a, n);
            continue;
        }
        for (Py_ssize_t i = 0; i < n; i++) {
            a[i] -= p;
        }
    }
}

/* ---- end of the training products ---- */

/* The buffers of one kernel call: each argument's view, the items of which
 * size it must hold, and its name for the error message. */
typedef struct {
    Py_buffer view;
    Py_ssize_t count;
    Py_ssize_t itemsize;
    const char *name;
} Arg;

#define MAX_ARGS 7

/* What every wrapper does around its kernel: parse the arguments (with
 * `format`, buffers as y* or w*, into args[i].view in order, then the sizes),
 * check each buffer's length, allocate scratch, run the kernel with the GIL
 * released, and release everything. A Call carries the parsed sizes between
 * the steps. */
typedef struct {
    Arg args[MAX_ARGS];
    int n_args;
    void *scratch;
} Call;

/* Raise ValueError unless every buffer holds exactly its count of items. */
static int check_lengths(Call *call)
{
    for (int i = 0; i < call->n_args; i++) {
        Arg *a = &call->args[i];
        if (a->count < 0 || a->view.len != a->count * a->itemsize) {
            PyErr_Format(PyExc_ValueError, "%s has %zd bytes, expected %zd", a->name, a->view.len,
                         a->count * a->itemsize);
            return -1;
        }
    }
    return 0;
}

/* Check the lengths, then allocate `scratch_bytes` (zeroed; at least one byte),
 * or set the exception and return -1. */
static int prepare(Call *call, Py_ssize_t scratch_bytes)
{
    call->scratch = NULL;
    if (check_lengths(call) < 0) {
        return -1;
    }
    call->scratch = PyMem_RawCalloc(scratch_bytes > 0 ? (size_t)scratch_bytes : 1, 1);
    if (call->scratch == NULL) {
        PyErr_NoMemory();
        return -1;
    }
    return 0;
}

/* Release the buffers and the scratch; None when `ok`, else NULL (exception set). */
static PyObject *finish(Call *call, int ok)
{
    for (int i = 0; i < call->n_args; i++) {
        PyBuffer_Release(&call->args[i].view);
    }
    PyMem_RawFree(call->scratch);
    if (!ok) {
        return NULL;
    }
    Py_RETURN_NONE;
}

/* Name and expected size of buffer i (after parsing: the sizes are known then). */
static void expect(Call *call, int i, const char *name, Py_ssize_t count, Py_ssize_t itemsize)
{
    call->args[i].name = name;
    call->args[i].count = count;
    call->args[i].itemsize = itemsize;
}

/* Parse (X, n_samples, n_features, lanes, c, n_groups, F), check the lengths and
 * run the frame-by-frame (many == 0) or the batch kernel (X transposed, its
 * rows padded to a multiple of SAMPLE_BLOCK samples). */
static PyObject *run_projection(PyObject *args, int many)
{
    Call call = {.n_args = 3};
    Py_buffer *X = &call.args[0].view, *lanes = &call.args[1].view, *F = &call.args[2].view;
    Py_ssize_t n_samples, n_features, c, n_groups;
    int path = FRAME_AUTO;
    if (!PyArg_ParseTuple(args, many ? "y*nny*nnw*" : "y*nny*nnw*|i", X, &n_samples,
                          &n_features, lanes, &c, &n_groups, F, &path)) {
        return NULL;
    }
    if (path < FRAME_AUTO || path > FRAME_BEXTR) {
        PyErr_Format(PyExc_ValueError, "path must be 0 to %d, got %d", FRAME_BEXTR, path);
        return NULL;
    }
    Py_ssize_t stride = (n_samples + SAMPLE_BLOCK - 1) / SAMPLE_BLOCK * SAMPLE_BLOCK;
    expect(&call, 0, many ? "XT" : "X", (many ? stride : n_samples) * n_features,
           sizeof(float));
    expect(&call, 1, "lanes", n_groups * c * LANES, sizeof(uint16_t));
    expect(&call, 2, "F", n_samples * n_groups * LANES, sizeof(float));
    if (prepare(&call, 0) < 0) {
        return finish(&call, 0);
    }
    Py_BEGIN_ALLOW_THREADS
    if (many) {
        project_many(X->buf, n_samples, stride, lanes->buf, c, n_groups, F->buf);
    } else {
        project_one(X->buf, n_samples, n_features, lanes->buf, c, n_groups, path, F->buf);
    }
    Py_END_ALLOW_THREADS
    return finish(&call, 1);
}

static PyObject *py_project_one(PyObject *self, PyObject *args)
{
    return run_projection(args, 0);
}

static PyObject *py_project_many(PyObject *self, PyObject *args)
{
    return run_projection(args, 1);
}

/* Parse (XT, n_samples, n_features, steps, offsets, n_groups, g0, g1, F) and
 * run project_tiles for the groups [g0, g1). */
static PyObject *py_project_tiles(PyObject *self, PyObject *args)
{
    Call call = {.n_args = 4};
    Py_buffer *XT = &call.args[0].view, *steps = &call.args[1].view,
              *offsets = &call.args[2].view, *F = &call.args[3].view;
    Py_ssize_t n_samples, n_features, n_groups, g0, g1;
    int portable = 0;
    if (!PyArg_ParseTuple(args, "y*nny*y*nnnw*|p", XT, &n_samples, &n_features, steps, offsets,
                          &n_groups, &g0, &g1, F, &portable)) {
        return NULL;
    }
    if (n_features < 1 || !(0 <= g0 && g0 < g1 && g1 <= n_groups)) {
        PyErr_Format(PyExc_ValueError, "need n_features >= 1 and 0 <= g0 < g1 <= n_groups, got"
                     " n_features=%zd, g0=%zd, g1=%zd, n_groups=%zd", n_features, g0, g1,
                     n_groups);
        return finish(&call, 0);
    }
    Py_ssize_t n_tiles = (n_samples + TILE_SAMPLES - 1) / TILE_SAMPLES;
    Py_ssize_t n_blocks = (n_features + PIXEL_BLOCK - 1) / PIXEL_BLOCK;
    Py_ssize_t n_steps = steps->len / (Py_ssize_t)(LANES * sizeof(uint16_t));
    expect(&call, 0, "XT", n_tiles * (n_features + 1) * TILE_SAMPLES, sizeof(float));
    expect(&call, 1, "steps", n_steps * LANES, sizeof(uint16_t));
    expect(&call, 2, "offsets", n_blocks * n_groups + 1, sizeof(int64_t));
    expect(&call, 3, "F", n_samples * (g1 - g0) * LANES, sizeof(float));
    if (prepare(&call, (g1 - g0) * LANES * TILE_SAMPLES * (Py_ssize_t)sizeof(float)) < 0) {
        return finish(&call, 0);
    }
    Py_BEGIN_ALLOW_THREADS
#if defined(SKD_X86)
    if (!portable && tiles_avx2()) {
        project_tiles_avx2(XT->buf, n_samples, n_features, steps->buf, n_steps, offsets->buf,
                           n_groups, g0, g1, n_blocks, call.scratch, F->buf);
    } else
#endif
    {
        project_tiles(XT->buf, n_samples, n_features, steps->buf, n_steps, offsets->buf,
                      n_groups, g0, g1, n_blocks, call.scratch, F->buf);
    }
    Py_END_ALLOW_THREADS
    return finish(&call, 1);
}

/* Parse (lanes, c, n_groups, n_neurons, n_features, offsets, steps) and run tile_layout:
 * the offsets when steps is empty, else the steps. */
static PyObject *py_tile_layout(PyObject *self, PyObject *args)
{
    Call call = {.n_args = 3};
    Py_buffer *lanes = &call.args[0].view, *offsets = &call.args[1].view,
              *steps = &call.args[2].view;
    Py_ssize_t c, n_groups, n_neurons, n_features;
    if (!PyArg_ParseTuple(args, "y*nnnnw*w*", lanes, &c, &n_groups, &n_neurons, &n_features,
                          offsets, steps)) {
        return NULL;
    }
    Py_ssize_t n_blocks = (n_features + PIXEL_BLOCK - 1) / PIXEL_BLOCK;
    Py_ssize_t n_steps = steps->len / (Py_ssize_t)(LANES * sizeof(uint16_t));
    expect(&call, 0, "lanes", n_groups * c * LANES, sizeof(uint16_t));
    expect(&call, 1, "offsets", n_blocks * n_groups + 1, sizeof(int64_t));
    expect(&call, 2, "steps", n_steps * LANES, sizeof(uint16_t));
    if (c < 1 || n_features < 1 || n_features >= 65536 || n_neurons > n_groups * LANES) {
        PyErr_SetString(PyExc_ValueError, "need c >= 1, 1 <= n_features < 65536 and"
                        " n_neurons <= n_groups * LANES");
        return finish(&call, 0);
    }
    if (prepare(&call, 0) < 0) {
        return finish(&call, 0);
    }
    Py_BEGIN_ALLOW_THREADS
    tile_layout(lanes->buf, c, n_groups, n_neurons, n_features, offsets->buf,
                n_steps ? steps->buf : NULL, n_steps);
    Py_END_ALLOW_THREADS
    return finish(&call, 1);
}

/* Parse (lanes, c, n_groups, n_neurons, n_features, offsets, neurons, steps)
 * and run quad_layout: the offsets and the neurons when steps is empty, else
 * the steps too. */
static PyObject *py_quad_layout(PyObject *self, PyObject *args)
{
    Call call = {.n_args = 4};
    Py_buffer *lanes = &call.args[0].view, *offsets = &call.args[1].view,
              *neurons = &call.args[2].view, *steps = &call.args[3].view;
    Py_ssize_t c, n_groups, n_neurons, n_features;
    if (!PyArg_ParseTuple(args, "y*nnnnw*w*w*", lanes, &c, &n_groups, &n_neurons, &n_features,
                          offsets, neurons, steps)) {
        return NULL;
    }
    Py_ssize_t n_blocks = (n_features + QUAD_BLOCK - 1) / QUAD_BLOCK;
    Py_ssize_t n_quads = n_groups * LANES / QUAD;
    Py_ssize_t n_steps = steps->len / (Py_ssize_t)(QUAD * sizeof(uint16_t));
    expect(&call, 0, "lanes", n_groups * c * LANES, sizeof(uint16_t));
    expect(&call, 1, "offsets", n_blocks * n_quads + 1, sizeof(int64_t));
    expect(&call, 2, "neurons", n_blocks * n_quads * QUAD, sizeof(int32_t));
    expect(&call, 3, "steps", n_steps * QUAD, sizeof(uint16_t));
    if (c < 1 || n_features < 1 || n_features >= 65536 || n_neurons > n_groups * LANES ||
        n_groups * LANES > INT32_MAX) {
        PyErr_SetString(PyExc_ValueError, "need c >= 1, 1 <= n_features < 65536 and"
                        " n_neurons <= n_groups * LANES < 2**31");
        return finish(&call, 0);
    }
    Py_ssize_t first_bytes = n_groups * LANES * (n_blocks + 1) * (Py_ssize_t)sizeof(int32_t);
    if (prepare(&call, first_bytes + QUAD_WINDOW * (Py_ssize_t)sizeof(QuadKey)) < 0) {
        return finish(&call, 0);
    }
    Py_BEGIN_ALLOW_THREADS
    quad_layout(lanes->buf, c, n_groups, n_neurons, n_features, offsets->buf, neurons->buf,
                n_steps ? steps->buf : NULL, n_steps, call.scratch,
                (QuadKey *)((char *)call.scratch + first_bytes));
    Py_END_ALLOW_THREADS
    return finish(&call, 1);
}

/* Parse (XT, n_samples, n_features, steps, offsets, neurons, n_groups, F[,
 * portable]) and run project_quads (or its AVX2 twin where the CPU has
 * AVX2): F (n_samples x n_groups * LANES) from the tiles XT of
 * project_tiles and the layout of quad_layout. */
static PyObject *py_project_quads(PyObject *self, PyObject *args)
{
    Call call = {.n_args = 5};
    Py_buffer *XT = &call.args[0].view, *steps = &call.args[1].view,
              *offsets = &call.args[2].view, *neurons = &call.args[3].view,
              *F = &call.args[4].view;
    Py_ssize_t n_samples, n_features, n_groups;
    int portable = 0;
    if (!PyArg_ParseTuple(args, "y*nny*y*y*nw*|p", XT, &n_samples, &n_features, steps, offsets,
                          neurons, &n_groups, F, &portable)) {
        return NULL;
    }
    if (n_features < 1 || n_groups < 1) {
        PyErr_Format(PyExc_ValueError, "need n_features >= 1 and n_groups >= 1, got"
                     " n_features=%zd, n_groups=%zd", n_features, n_groups);
        return finish(&call, 0);
    }
    Py_ssize_t n_tiles = (n_samples + TILE_SAMPLES - 1) / TILE_SAMPLES;
    Py_ssize_t n_blocks = (n_features + QUAD_BLOCK - 1) / QUAD_BLOCK;
    Py_ssize_t n_quads = n_groups * LANES / QUAD;
    Py_ssize_t n_steps = steps->len / (Py_ssize_t)(QUAD * sizeof(uint16_t));
    expect(&call, 0, "XT", n_tiles * (n_features + 1) * TILE_SAMPLES, sizeof(float));
    expect(&call, 1, "steps", n_steps * QUAD, sizeof(uint16_t));
    expect(&call, 2, "offsets", n_blocks * n_quads + 1, sizeof(int64_t));
    expect(&call, 3, "neurons", n_blocks * n_quads * QUAD, sizeof(int32_t));
    expect(&call, 4, "F", n_samples * n_groups * LANES, sizeof(float));
    if (prepare(&call, n_groups * LANES * TILE_SAMPLES * (Py_ssize_t)sizeof(float)) < 0) {
        return finish(&call, 0);
    }
    Py_BEGIN_ALLOW_THREADS
#if defined(SKD_X86)
    if (!portable && __builtin_cpu_supports("avx2")) {
        project_quads_avx2(XT->buf, n_samples, n_features, steps->buf, n_steps, offsets->buf,
                           neurons->buf, n_quads, call.scratch, F->buf);
    } else
#endif
    {
        project_quads(XT->buf, n_samples, n_features, steps->buf, n_steps, offsets->buf,
                      neurons->buf, n_quads, call.scratch, F->buf);
    }
    Py_END_ALLOW_THREADS
    return finish(&call, 1);
}

/* Whether int16 sums of the rows that n_codes codes (of n_neurons bytes)
 * select are exact: no sum can leave [-32768, 32767] with at most 255 rows
 * of int8 weights a code (255 * -128 = -32640; 257 rows of -128 would
 * wrap). */
static int fits_int16(const uint8_t *codes, Py_ssize_t n_codes, Py_ssize_t n_neurons)
{
    Py_ssize_t most = 0;
    for (Py_ssize_t r = 0; r < n_codes; r++) {
        Py_ssize_t n = 0;
        for (Py_ssize_t j = 0; j < n_neurons; j++) {
            n += codes[r * n_neurons + j] != 0;
        }
        most = n > most ? n : most;
    }
    return most <= INT16_MAX / 128;
}

/* The sizes of a logits call. */
typedef struct {
    Py_ssize_t n_members, n_neurons, n_classes, stride, n_samples;
} LogitsShape;

/* Parse (W, n_members, n_neurons, n_classes, stride, codes, n_samples, scale,
 * bias, out) into call->args and z, and check them; W has rows of `stride`
 * classes for every neuron, or (quads) for every neuron of ceil(n_neurons / 4)
 * quads, 4 bytes a class; with `portable` (or NULL), an optional last
 * argument: whether to force the portable loop. 0, or -1 with the exception
 * set (call to finish). */
static int parse_logits(PyObject *args, Call *call, LogitsShape *z, int quads, int *portable)
{
    Arg *a = call->args;
    call->n_args = 0;
    int ignored = 0;
    if (!PyArg_ParseTuple(args, portable ? "y*nnnny*ny*y*w*|p" : "y*nnnny*ny*y*w*", &a[0].view,
                          &z->n_members, &z->n_neurons, &z->n_classes, &z->stride, &a[1].view,
                          &z->n_samples, &a[2].view, &a[3].view, &a[4].view,
                          portable ? portable : &ignored)) {
        return -1;
    }
    call->n_args = 5;
    Py_ssize_t rows = quads ? 4 * ((z->n_neurons + 3) / 4) : z->n_neurons;
    expect(call, 0, "W", z->n_members * rows * z->stride, 1);
    expect(call, 1, "codes", z->n_samples * z->n_members * z->n_neurons, 1);
    expect(call, 2, "scale", z->n_members, sizeof(float));
    expect(call, 3, "bias", z->n_members * z->n_classes, sizeof(float));
    expect(call, 4, "out", z->n_members * z->n_samples * z->n_classes, sizeof(float));
    if (z->n_classes < 1 || z->stride < z->n_classes || z->stride % NARROW != 0) {
        PyErr_Format(PyExc_ValueError, "need 1 <= n_classes <= stride, stride a multiple of %d,"
                     " got n_classes=%zd, stride=%zd", NARROW, z->n_classes, z->stride);
        return -1;
    }
    return 0;
}

static PyObject *py_logits(PyObject *self, PyObject *args)
{
    Call call = {.n_args = 0};
    LogitsShape z;
    if (parse_logits(args, &call, &z, 0, NULL) < 0) {
        return call.n_args ? finish(&call, 0) : NULL;
    }
    Py_buffer *W = &call.args[0].view, *codes = &call.args[1].view, *scale = &call.args[2].view,
              *bias = &call.args[3].view, *out = &call.args[4].view;
    Py_ssize_t n_members = z.n_members, n_neurons = z.n_neurons, n_samples = z.n_samples;
    Py_ssize_t n_rows = n_samples * n_neurons;
    if (prepare(&call, (n_rows + n_samples) * (Py_ssize_t)sizeof(Py_ssize_t)) < 0) {
        return finish(&call, 0);
    }
    Py_ssize_t *offsets = call.scratch, *counts = offsets + n_rows;
    Py_BEGIN_ALLOW_THREADS
    const uint8_t *c = codes->buf;
    if (fits_int16(c, n_samples * n_members, n_neurons)) {
        logits16(W->buf, n_members, n_neurons, z.n_classes, z.stride, c, n_samples, scale->buf,
                 bias->buf, offsets, counts, out->buf);
    } else {
        logits32(W->buf, n_members, n_neurons, z.n_classes, z.stride, c, n_samples, scale->buf,
                 bias->buf, offsets, counts, out->buf);
    }
    Py_END_ALLOW_THREADS
    return finish(&call, 1);
}

/* The int16 row kernels' calls (logits_stream, logits_tables): the
 * arguments of logits (W the padded rows), and optionally whether to force
 * the portable loop. Codes of more than 255 ones take logits32, whose
 * offsets and counts lead the scratch; the kernel's own scratch follows. */
enum { INT16_STREAM, INT16_TABLES };

static PyObject *run_int16_logits(PyObject *args, int kind)
{
    Call call = {.n_args = 0};
    LogitsShape z;
    int portable = 0;
    if (parse_logits(args, &call, &z, 0, &portable) < 0) {
        return call.n_args ? finish(&call, 0) : NULL;
    }
    Py_ssize_t n_members = z.n_members, n_neurons = z.n_neurons, n_samples = z.n_samples;
    Py_ssize_t n_rows = n_samples * n_neurons;
    Py_ssize_t fallback = (n_rows + n_samples) * (Py_ssize_t)sizeof(Py_ssize_t);
    /* logits_stream: row pointers, members' starts, int16 sums, a zero row */
    Py_ssize_t n_pointers = n_members * (n_neurons + STREAM_ROWS) + STREAM_AHEAD;
    Py_ssize_t stream = (n_pointers + n_members + 1) * (Py_ssize_t)sizeof(void *) + 3 * z.stride;
    /* logits_tables: a chunk's tables (32-byte aligned) and the codes' partial
     * sums, the entries' offsets, a zero row */
    Py_ssize_t n4 = (n_neurons + 3) / 4;
    Py_ssize_t n_blocks = (n_samples + TABLE_SAMPLES - 1) / TABLE_SAMPLES;
    Py_ssize_t table = (QUAD_CHUNK * 16 * TABLE_WIDTH + (n_samples + 1) * TABLE_WIDTH)
                       * (Py_ssize_t)sizeof(int16_t);
    Py_ssize_t n_entries = n_blocks * TABLE_SAMPLES * n4;
    Py_ssize_t tables = 32 + table + n_entries * (Py_ssize_t)sizeof(uint16_t) + TABLE_WIDTH;
    if (prepare(&call, fallback + (kind == INT16_STREAM ? stream : tables)) < 0) {
        return finish(&call, 0);
    }
    Py_ssize_t *offsets = call.scratch, *counts = offsets + n_rows;
    char *own = (char *)(counts + n_samples); /* calloc'd: the zero rows are zeros */
    const int8_t *W = call.args[0].view.buf;
    const uint8_t *codes = call.args[1].view.buf;
    const float *scale = call.args[2].view.buf, *bias = call.args[3].view.buf;
    float *out = call.args[4].view.buf;
    Py_BEGIN_ALLOW_THREADS
    if (!fits_int16(codes, n_samples * n_members, n_neurons)) {
        logits32(W, n_members, n_neurons, z.n_classes, z.stride, codes, n_samples, scale, bias,
                 offsets, counts, out);
    } else if (kind == INT16_STREAM) {
        const int8_t **rows = (const int8_t **)own;
        Py_ssize_t *starts = (Py_ssize_t *)(rows + n_pointers);
        int16_t *acc = (int16_t *)(starts + n_members + 1);
        const int8_t *zeros = (const int8_t *)(acc + z.stride);
        logits_stream(W, n_members, n_neurons, z.n_classes, z.stride, codes, n_samples, scale,
                      bias, portable, rows, starts, acc, zeros, out);
    } else {
        int16_t *T = (int16_t *)(own + (32 - (uintptr_t)own % 32) % 32);
        uint16_t *nib = (uint16_t *)((char *)T + table);
        const int8_t *zeros = (const int8_t *)(nib + n_entries);
        logits_tables(W, n_members, n_neurons, z.n_classes, z.stride, codes, n_samples, scale,
                      bias, portable, nib, T, zeros, out);
    }
    Py_END_ALLOW_THREADS
    return finish(&call, 1);
}

static PyObject *py_logits_stream(PyObject *self, PyObject *args)
{
    return run_int16_logits(args, INT16_STREAM);
}

static PyObject *py_logits_tables(PyObject *self, PyObject *args)
{
    return run_int16_logits(args, INT16_TABLES);
}

/* Parse the arguments of logits_dot and run it, or with `tiles` logits_amx
 * (the same layout, arguments and bits). */
static PyObject *run_dot(PyObject *args, int tiles)
{
    Call call = {.n_args = 0};
    LogitsShape z;
    if (parse_logits(args, &call, &z, 1, NULL) < 0) {
        return call.n_args ? finish(&call, 0) : NULL;
    }
    if (!(tiles ? has_amx() : has_dot())) {
        PyErr_SetString(PyExc_RuntimeError,
                        tiles ? "logits_amx needs a CPU with AMX-INT8, and Linux's leave to use"
                                " its tiles"
                              : "logits_dot needs a CPU with AVX-512 VNNI");
        return finish(&call, 0);
    }
    /* logits_amx's codes (rows of whole tiles of 64 neurons) and sums, or
     * logits_dot's codes */
    Py_ssize_t arow = (z.n_neurons + 63) / 64 * 64;
    Py_ssize_t scratch = tiles ? AMX_ROWS * arow + AMX_ROWS * 32 * (Py_ssize_t)sizeof(int32_t)
                               : DOT_SAMPLES * 4 * ((z.n_neurons + 3) / 4);
    if (prepare(&call, scratch) < 0) {
        return finish(&call, 0);
    }
#if defined(SKD_X86)
    const void *W = call.args[0].view.buf, *codes = call.args[1].view.buf;
    const float *scale = call.args[2].view.buf, *bias = call.args[3].view.buf;
    float *out = call.args[4].view.buf;
    Py_BEGIN_ALLOW_THREADS
    if (tiles) {
#if defined(SKD_AMX)
        logits_amx(W, z.n_members, z.n_neurons, z.n_classes, z.stride, codes, z.n_samples, scale,
                   bias, call.scratch, (int32_t *)((uint8_t *)call.scratch + AMX_ROWS * arow),
                   out);
#endif
    } else {
        logits_dot(W, z.n_members, z.n_neurons, z.n_classes, z.stride, codes, z.n_samples,
                   scale, bias, call.scratch, out);
    }
    Py_END_ALLOW_THREADS
#endif
    return finish(&call, 1);
}

static PyObject *py_logits_dot(PyObject *self, PyObject *args)
{
    return run_dot(args, 0);
}

static PyObject *py_logits_amx(PyObject *self, PyObject *args)
{
    return run_dot(args, 1);
}

/* Parse the arguments of logits_dot (and `portable`) and run logits_madd. */
static PyObject *py_logits_madd(PyObject *self, PyObject *args)
{
    Call call = {.n_args = 0};
    LogitsShape z;
    int portable = 0;
    if (parse_logits(args, &call, &z, 1, &portable) < 0) {
        return call.n_args ? finish(&call, 0) : NULL;
    }
    Py_ssize_t n_rows = (z.n_samples + MADD_SAMPLES - 1) / MADD_SAMPLES * MADD_SAMPLES;
    if (prepare(&call, n_rows * 4 * ((z.n_neurons + 3) / 4)) < 0) {
        return finish(&call, 0);
    }
    const void *W = call.args[0].view.buf, *codes = call.args[1].view.buf;
    const float *scale = call.args[2].view.buf, *bias = call.args[3].view.buf;
    float *out = call.args[4].view.buf;
    Py_BEGIN_ALLOW_THREADS
    logits_madd(W, z.n_members, z.n_neurons, z.n_classes, z.stride, codes, z.n_samples, scale,
                bias, portable, call.scratch, out);
    Py_END_ALLOW_THREADS
    return finish(&call, 1);
}


static PyObject *py_amx(PyObject *self, PyObject *args)
{
    return PyBool_FromLong(has_amx());
}

/* Raise ValueError unless `variant` is 0 (no exp), EXP_NUMPY_SIMD or EXP_LIBM. */
static int check_exp_variant(int variant)
{
    if (variant != 0 && variant != EXP_NUMPY_SIMD && variant != EXP_LIBM) {
        PyErr_Format(PyExc_ValueError, "exp variant must be 0, %d or %d, got %d",
                     EXP_NUMPY_SIMD, EXP_LIBM, variant);
        return -1;
    }
    return 0;
}

/* Parse (scores, n_members, n_queries, n_places, r, block) and add the
 * members' votes into block; `normalise` (scores writable) divides each row
 * by its sum first, and takes (exp_variant, portable) too: with an
 * exp_variant, the rows are logits, shifted and exponentiated first. */
static PyObject *run_vote(PyObject *args, int normalise)
{
    Call call = {.n_args = 2};
    Py_buffer *scores = &call.args[0].view, *block = &call.args[1].view;
    Py_ssize_t n_members, n_queries, n_places, r;
    int exp_variant = 0, portable = 0, keep = 1;
    if (!PyArg_ParseTuple(args, normalise ? "w*nnnnw*|ipp" : "y*nnnnw*", scores, &n_members,
                          &n_queries, &n_places, &r, block, &exp_variant, &portable, &keep)) {
        return NULL;
    }
    expect(&call, 0, "scores", n_members * n_queries * n_places, sizeof(float));
    expect(&call, 1, "block", n_queries * n_places, sizeof(float));
    if (n_places < 1 || r < 0) {
        PyErr_SetString(PyExc_ValueError, "need n_places >= 1, r >= 0");
        return finish(&call, 0);
    }
    if (check_exp_variant(exp_variant) < 0) {
        return finish(&call, 0);
    }
    /* a window wider than the route is the whole route; the clamp also keeps
     * best + r from overflowing (undefined behaviour) for any r */
    if (r > n_places) {
        r = n_places;
    }
    if (prepare(&call, 0) < 0) {
        return finish(&call, 0);
    }
    Py_BEGIN_ALLOW_THREADS
    /* without normalise the scores are only read */
    vote_members(scores->buf, n_members, n_queries, n_places, r, normalise && !keep ? 2 : normalise,
                 exp_variant, portable, block->buf);
    Py_END_ALLOW_THREADS
    return finish(&call, 1);
}

static PyObject *py_vote_members(PyObject *self, PyObject *args)
{
    return run_vote(args, 0);
}

static PyObject *py_normalise_vote_members(PyObject *self, PyObject *args)
{
    return run_vote(args, 1);
}

/* Bytes of a FrameScratch for members of n_neurons neurons in n_groups
 * groups, n_classes places in rows of `stride`: the row kernels' parts
 * (keys, rows, starts, offsets, acc, zeros) and, with `shared`, the
 * activations, scores and codes too. */
static Py_ssize_t frame_scratch_bytes(Py_ssize_t n_members, Py_ssize_t n_neurons,
                                      Py_ssize_t n_groups, Py_ssize_t n_classes,
                                      Py_ssize_t stride, int shared)
{
    Py_ssize_t n_pointers = n_members * (n_neurons + STREAM_ROWS) + STREAM_AHEAD;
    Py_ssize_t words = n_pointers + (n_members + 1) + n_neurons + 1; /* rows, starts, offsets */
    Py_ssize_t bytes = words * (Py_ssize_t)sizeof(void *) +
                       n_neurons * (Py_ssize_t)sizeof(uint32_t) + 3 * stride;
    if (shared) {
        bytes += (n_groups * LANES + n_members * n_classes) * (Py_ssize_t)sizeof(float) +
                 n_members * n_neurons;
    }
    return bytes;
}

/* Carve a FrameScratch of frame_scratch_bytes(...) out of `mem`, widest
 * items first (each part aligned for its type): pointers, floats, keys, the
 * int16 sums, the zero row, the codes. Uninitialised but for the zero row:
 * every other part is written before it is read (zeroing all of it, about
 * 0.2 MB a half of the benchmark model, took longer than a call's checks). */
static void frame_scratch(void *mem, Py_ssize_t n_members, Py_ssize_t n_neurons,
                          Py_ssize_t n_groups, Py_ssize_t n_classes, Py_ssize_t stride,
                          int shared, FrameScratch *s)
{
    Py_ssize_t n_pointers = n_members * (n_neurons + STREAM_ROWS) + STREAM_AHEAD;
    s->rows = mem;
    s->starts = (Py_ssize_t *)(s->rows + n_pointers);
    s->offsets = s->starts + n_members + 1;
    float *floats = (float *)(s->offsets + n_neurons + 1);
    s->F = shared ? floats : NULL;
    s->scores = shared ? floats + n_groups * LANES : NULL;
    s->keys = (uint32_t *)(shared ? s->scores + n_members * n_classes : floats);
    s->acc = (int16_t *)(s->keys + n_neurons);
    s->zeros = (const int8_t *)(s->acc + stride);
    s->codes = shared ? (uint8_t *)(s->zeros + stride) : NULL;
    memset((int8_t *)s->zeros, 0, (size_t)stride);
}

/* One frame_vote call: its buffers (held between parsing and release), its
 * sizes and its scratch. */
typedef struct {
    Call call;
    FrameScratch s;
    Py_ssize_t n_features, c, n_groups, first, n_members, n_neurons, k, n_classes, stride, r;
    Py_ssize_t per_block, defer, n_blocks;
    int exp_variant, stream;
} FrameJob;

/* Parse one frame_vote argument tuple (x, n_features, lanes, c, n_groups,
 * first, n_members, n_neurons, k, W, n_classes, stride, scale, bias, r,
 * per_block, exp_variant, stream, defer, pending, blocks) into `j`, check
 * it and allocate its scratch: 0, or -1 with the exception set and nothing
 * held. */
static int frame_job_parse(PyObject *args, FrameJob *j)
{
    memset(j, 0, sizeof *j);
    j->call.n_args = 7;
    Arg *a = j->call.args;
    if (!PyTuple_Check(args)) {
        PyErr_SetString(PyExc_TypeError, "frame_vote: expected a tuple of arguments");
        return -1;
    }
    if (!PyArg_ParseTuple(args, "y*ny*nnnnnny*nny*y*nnipnw*w*", &a[0].view, &j->n_features,
                          &a[1].view, &j->c, &j->n_groups, &j->first, &j->n_members,
                          &j->n_neurons, &j->k, &a[2].view, &j->n_classes, &j->stride,
                          &a[3].view, &a[4].view, &j->r, &j->per_block, &j->exp_variant,
                          &j->stream, &j->defer, &a[5].view, &a[6].view)) {
        j->call.n_args = 0; /* PyArg_ParseTuple released what it took */
        return -1;
    }
    Py_ssize_t n_features = j->n_features, c = j->c, n_groups = j->n_groups;
    Py_ssize_t n_members = j->n_members, n_neurons = j->n_neurons, k = j->k;
    Py_ssize_t n_classes = j->n_classes, stride = j->stride, per_block = j->per_block;
    Py_ssize_t defer = j->defer, voted = n_members - defer;
    j->n_blocks = per_block > 0 && voted > 0 ? (voted + per_block - 1) / per_block : 0;
    Call *call = &j->call;
    expect(call, 0, "x", n_features, sizeof(float));
    expect(call, 1, "lanes", n_groups * c * LANES, sizeof(uint16_t));
    expect(call, 2, "W", n_members * n_neurons * stride, 1);
    expect(call, 3, "scale", n_members, sizeof(float));
    expect(call, 4, "bias", n_members * n_classes, sizeof(float));
    expect(call, 5, "pending", defer * n_classes, sizeof(float));
    expect(call, 6, "blocks", j->n_blocks * n_classes, sizeof(float));
    if (n_members < 1 || n_neurons < 2 || k < 1 || k >= n_neurons || k > INT16_MAX / 128 ||
        j->first < 0 || j->first + n_members * n_neurons > n_groups * LANES || n_classes < 1 ||
        stride < n_classes || stride % NARROW != 0 || j->r < 0 || per_block < 1 || defer < 0 ||
        defer > n_members) {
        PyErr_Format(PyExc_ValueError, "frame_vote: need 1 <= k < n_neurons, k <= %d, the"
                     " members' neurons inside the groups, 1 <= n_classes <= stride (a multiple"
                     " of %d), r >= 0, per_block >= 1, 0 <= defer <= n_members",
                     INT16_MAX / 128, NARROW);
        finish(call, 0);
        return -1;
    }
    if (check_exp_variant(j->exp_variant) < 0 || j->exp_variant == 0) {
        if (!PyErr_Occurred()) {
            PyErr_SetString(PyExc_ValueError, "frame_vote needs an exp variant (1 or 2)");
        }
        finish(call, 0);
        return -1;
    }
    if (j->r > n_classes) {
        j->r = n_classes;
    }
    Py_ssize_t bytes = frame_scratch_bytes(n_members, n_neurons, n_groups, n_classes, stride, 1);
    call->scratch = NULL;
    if (check_lengths(call) < 0 ||
        (call->scratch = PyMem_RawMalloc(bytes > 0 ? (size_t)bytes : 1)) == NULL) {
        if (!PyErr_Occurred()) {
            PyErr_NoMemory();
        }
        finish(call, 0);
        return -1;
    }
    frame_scratch(call->scratch, n_members, n_neurons, n_groups, n_classes, stride, 1, &j->s);
    return 0;
}

/* frame_vote of a parsed job (no Python object touched: any thread). */
static int frame_job_run(FrameJob *j)
{
    Arg *a = j->call.args;
    return frame_vote(a[0].view.buf, j->n_features, a[1].view.buf, j->c, j->first,
                      j->n_members, j->n_neurons, j->k, a[2].view.buf, j->n_classes, j->stride,
                      a[3].view.buf, a[4].view.buf, j->r, j->per_block, j->exp_variant,
                      j->stream, j->defer, &j->s, a[5].view.buf, a[6].view.buf);
}

/* Release a parsed job's buffers and scratch (with the GIL): 0, or -1 with
 * the exception set. */
static int frame_job_release(FrameJob *j)
{
    PyObject *released = finish(&j->call, 1);
    if (released == NULL) {
        return -1;
    }
    Py_DECREF(released);
    return 0;
}

/* frame_vote(x, n_features, lanes, c, n_groups, first, n_members, n_neurons,
 * k, W, n_classes, stride, scale, bias, r, per_block, exp_variant, stream,
 * defer, pending, blocks): True, or False where an activation is not
 * finite. */
static PyObject *py_frame_vote(PyObject *self, PyObject *args)
{
    FrameJob j;
    if (frame_job_parse(args, &j) < 0) {
        return NULL;
    }
    int ok;
    Py_BEGIN_ALLOW_THREADS
    ok = frame_job_run(&j) == 0;
    Py_END_ALLOW_THREADS
    if (frame_job_release(&j) < 0) {
        return NULL;
    }
    return PyBool_FromLong(ok);
}

/* ---- One frame on two threads: the extension's own helper thread ----
 *
 * Handing half of a frame to a Python thread (concurrent.futures) costs the
 * caller the submission (about 16 us on the 2-core AMD EPYC virtual
 * machine), the helper its Python code before and after its compiled call
 * (with the GIL), and the caller a wake-up where it waits for the result
 * (about 30 us there). frame_vote_pair hands work to a POSIX thread of this
 * module that runs without the interpreter: the caller posts the job under
 * a mutex, and the two threads share the frame's members, the helper taking
 * them from the first member up, the caller from the last down, a quarter of
 * what is left at a time (at least FRAME_GRAIN members), until they meet
 * (guided self-scheduling); a half that runs slower (a helper that
 * began late, a core that the machine gave to other work for a while, the
 * slower cores of a big.LITTLE CPU) then scores fewer members, and the two
 * end within a grain of each other. Each thread then votes its own members'
 * blocks; the caller adds its first members to the block the helper's last
 * members began, after them. Where the helper has not begun by the time the
 * caller is done (its core busy elsewhere), the caller has scored every
 * member and takes the job back. One frame at a time uses the helper; a
 * concurrent caller runs its frame alone. Where POSIX threads are not there
 * (Windows), the module has no frame_vote_pair and the Python side shares
 * the frame through its thread pool. */
#if defined(__unix__) || defined(__APPLE__)
#define SKD_HELPER 1
#include <pthread.h>
#include <signal.h>
#include <time.h>

/* At most this long the caller spins for the helper's end (ns). */
#define HELPER_SPIN_NS 100000L
/* The fewest members a thread claims at a time: the two threads end within
 * one such grain of each other (about 25 us of the benchmark model's 2). */
#define FRAME_GRAIN 2
#if defined(__x86_64__) || defined(__i386__)
#define SKD_RELAX() __builtin_ia32_pause()
#elif defined(__aarch64__)
#define SKD_RELAX() __asm__ __volatile__("yield")
#else
#define SKD_RELAX() ((void)0)
#endif

/* One frame's members shared by two threads: the claimed range's ends
 * (lo << 32 | hi: the helper's next member, the caller's last plus one),
 * whether an activation was not finite, and each thread's row-kernel
 * scratch; the activations, codes and scores are the job's. */
typedef struct {
    FrameJob *job;
    FrameScratch scratch[2]; /* the helper's, the caller's */
    uint64_t range;
    int bad;
} FrameShare;

/* Claim the next grain from the low end (the helper) or the high end (the
 * caller) into [*lo, *hi): 1, or 0 where the two ends have met. */
static int frame_claim(FrameShare *f, int high, Py_ssize_t *lo, Py_ssize_t *hi)
{
    uint64_t old = __atomic_load_n(&f->range, __ATOMIC_ACQUIRE), new;
    do {
        uint64_t a = old >> 32, b = old & 0xffffffffu;
        if (a >= b) {
            return 0;
        }
        /* a quarter of what is left, at least a grain: few claims while the
         * threads are far apart, small ones where they are about to meet */
        uint64_t g = (b - a) / 4 > FRAME_GRAIN ? (b - a) / 4 : FRAME_GRAIN;
        g = g < b - a ? g : b - a;
        if (high) {
            *hi = (Py_ssize_t)b;
            *lo = (Py_ssize_t)(b - g);
            new = a << 32 | (uint64_t)*lo;
        } else {
            *lo = (Py_ssize_t)a;
            *hi = (Py_ssize_t)(a + g);
            new = (uint64_t)*hi << 32 | b;
        }
    } while (!__atomic_compare_exchange_n(&f->range, &old, new, 1, __ATOMIC_ACQ_REL,
                                          __ATOMIC_ACQUIRE));
    return 1;
}

/* Score grains from one end until the ends meet (or an activation is not
 * finite: -1); *meet is then where they met. */
static int frame_share_score(FrameShare *f, int high, Py_ssize_t *meet)
{
    FrameJob *j = f->job;
    Arg *a = j->call.args;
    Py_ssize_t lo, hi;
    while (!__atomic_load_n(&f->bad, __ATOMIC_RELAXED) && frame_claim(f, high, &lo, &hi)) {
        if (frame_score(a[0].view.buf, j->n_features, a[1].view.buf, j->c, j->first, lo, hi,
                        j->n_neurons, j->k, a[2].view.buf, j->n_classes, j->stride,
                        a[3].view.buf, a[4].view.buf, j->stream, &f->scratch[high], j->s.F,
                        j->s.codes, j->s.scores) < 0) {
            __atomic_store_n(&f->bad, 1, __ATOMIC_RELAXED);
        }
    }
    *meet = (Py_ssize_t)(__atomic_load_n(&f->range, __ATOMIC_ACQUIRE) >> 32);
    return __atomic_load_n(&f->bad, __ATOMIC_RELAXED) ? -1 : 0;
}

/* The helper's part: its grains from member 0 up, then the votes of the
 * members it scored (from 0 to where the two met). */
static int frame_share_low(void *arg)
{
    FrameShare *f = arg;
    FrameJob *j = f->job;
    Py_ssize_t meet;
    if (frame_share_score(f, 0, &meet) < 0) {
        return -1;
    }
    vote_blocks(j->s.scores, 0, meet, j->n_classes, j->r, j->per_block, j->exp_variant,
                j->call.args[6].view.buf);
    return 0;
}

enum { HELPER_IDLE, HELPER_POSTED, HELPER_TAKEN, HELPER_DONE };

static struct {
    pthread_mutex_t lock;
    pthread_cond_t work, done;
    int started, busy, state, result;
    int (*run)(void *);
    void *arg;
} helper = {PTHREAD_MUTEX_INITIALIZER, PTHREAD_COND_INITIALIZER, PTHREAD_COND_INITIALIZER,
            0, 0, HELPER_IDLE, 0, NULL, NULL};

static void *helper_main(void *unused)
{
    (void)unused;
    pthread_mutex_lock(&helper.lock);
    for (;;) {
        while (helper.state != HELPER_POSTED) {
            pthread_cond_wait(&helper.work, &helper.lock);
        }
        __atomic_store_n(&helper.state, HELPER_TAKEN, __ATOMIC_RELEASE);
        int (*run)(void *) = helper.run;
        void *arg = helper.arg;
        pthread_mutex_unlock(&helper.lock);
        int result = run(arg);
        pthread_mutex_lock(&helper.lock);
        helper.result = result;
        __atomic_store_n(&helper.state, HELPER_DONE, __ATOMIC_RELEASE);
        pthread_cond_signal(&helper.done);
    }
    return NULL;
}

/* A forked child has no helper thread: start afresh (the parent's lock may
 * have been held by a thread that the child does not have). */
static void helper_after_fork(void)
{
    pthread_mutex_init(&helper.lock, NULL);
    pthread_cond_init(&helper.work, NULL);
    pthread_cond_init(&helper.done, NULL);
    helper.started = helper.busy = 0;
    __atomic_store_n(&helper.state, HELPER_IDLE, __ATOMIC_RELEASE);
    helper.run = NULL;
    helper.arg = NULL;
}

/* Start the helper thread (signals blocked in it: they belong to the
 * interpreter's threads), with the lock held: 0, or -1 where it cannot. */
static int helper_start(void)
{
    static int registered = 0;
    if (!registered) {
        if (pthread_atfork(NULL, NULL, helper_after_fork) != 0) {
            return -1;
        }
        registered = 1;
    }
    sigset_t all, old;
    sigfillset(&all);
    pthread_sigmask(SIG_SETMASK, &all, &old);
    pthread_attr_t attr;
    pthread_t thread;
    int failed = pthread_attr_init(&attr) != 0;
    if (!failed) {
        pthread_attr_setdetachstate(&attr, PTHREAD_CREATE_DETACHED);
        failed = pthread_create(&thread, &attr, helper_main, NULL) != 0;
        pthread_attr_destroy(&attr);
    }
    pthread_sigmask(SIG_SETMASK, &old, NULL);
    if (failed) {
        return -1;
    }
    helper.started = 1;
    return 0;
}

/* Post run(arg) to the helper: 1, or 0 where the helper is busy with another
 * frame or cannot start (the caller then does the work itself). */
static int helper_post(int (*run)(void *), void *arg)
{
    pthread_mutex_lock(&helper.lock);
    int posted = !helper.busy && (helper.started || helper_start() == 0);
    if (posted) {
        helper.busy = 1;
        helper.run = run;
        helper.arg = arg;
        __atomic_store_n(&helper.state, HELPER_POSTED, __ATOMIC_RELEASE);
        pthread_cond_signal(&helper.work);
    }
    pthread_mutex_unlock(&helper.lock);
    return posted;
}

/* The posted job's result, waiting for it; or, where the helper has not
 * taken it yet, the job taken back and run here. */
static int helper_collect(void)
{
    /* The helper ends about when we do: wait up to HELPER_SPIN_NS on its
     * state before sleeping on the condition, whose wake-up takes 20 to 35
     * us on a virtual machine (the core would be idle meanwhile anyway). */
    struct timespec t0, t;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    for (int i = 1; __atomic_load_n(&helper.state, __ATOMIC_ACQUIRE) == HELPER_TAKEN; i++) {
        SKD_RELAX();
        if (i % 64 == 0) {
            clock_gettime(CLOCK_MONOTONIC, &t);
            if ((t.tv_sec - t0.tv_sec) * 1000000000L + (t.tv_nsec - t0.tv_nsec) > HELPER_SPIN_NS) {
                break;
            }
        }
    }
    pthread_mutex_lock(&helper.lock);
    int result;
    if (helper.state == HELPER_POSTED) {
        int (*run)(void *) = helper.run;
        void *arg = helper.arg;
        __atomic_store_n(&helper.state, HELPER_IDLE, __ATOMIC_RELEASE);
        helper.busy = 0;
        pthread_mutex_unlock(&helper.lock);
        return run(arg);
    }
    while (helper.state != HELPER_DONE) {
        pthread_cond_wait(&helper.done, &helper.lock);
    }
    result = helper.result;
    __atomic_store_n(&helper.state, HELPER_IDLE, __ATOMIC_RELEASE);
    helper.busy = 0;
    pthread_mutex_unlock(&helper.lock);
    return result;
}

/* frame_vote_pair(args, out): frame_vote(*args) of every member of a stack
 * (defer 0), the members shared with the helper thread, and out (n_classes
 * floats) the sum of the blocks, in order, each added to the sum of those
 * before (numpy's np.add.reduce along the blocks: the same bits). True, or
 * False where an activation is not finite (out is then not written). */
static PyObject *py_frame_vote_pair(PyObject *self, PyObject *args)
{
    PyObject *job_args;
    Py_buffer out;
    if (!PyArg_ParseTuple(args, "Ow*", &job_args, &out)) {
        return NULL;
    }
    FrameShare f;
    FrameJob *j = &(FrameJob){0};
    if (frame_job_parse(job_args, j) < 0) {
        PyBuffer_Release(&out);
        return NULL;
    }
    f.job = j;
    Py_ssize_t n_classes = j->n_classes, n = j->n_members;
    if (j->defer != 0 || j->first != 0 || j->n_neurons % LANES != 0 || n > 0x7fffffff ||
        out.len != n_classes * (Py_ssize_t)sizeof(float)) {
        PyErr_SetString(PyExc_ValueError, "frame_vote_pair: needs defer = 0, first = 0, whole"
                        " groups of neurons a member, and out of n_classes floats");
        frame_job_release(j);
        PyBuffer_Release(&out);
        return NULL;
    }
    /* the helper's row-kernel scratch (the caller's, with the shared parts,
     * is the job's) */
    void *mem = PyMem_RawMalloc((size_t)frame_scratch_bytes(n, j->n_neurons, j->n_groups,
                                                            n_classes, j->stride, 0));
    if (mem == NULL) {
        frame_job_release(j);
        PyBuffer_Release(&out);
        return PyErr_NoMemory();
    }
    frame_scratch(mem, n, j->n_neurons, j->n_groups, n_classes, j->stride, 0, &f.scratch[0]);
    f.scratch[1] = j->s;
    f.range = (uint64_t)n; /* lo 0, hi n */
    f.bad = 0;
    int ok;
    Py_BEGIN_ALLOW_THREADS
    Py_ssize_t meet;
    float *blocks = j->call.args[6].view.buf, *scores = j->s.scores;
    int posted = helper_post(frame_share_low, &f);
    int mine = frame_share_score(&f, 1, &meet);
    Py_ssize_t shared_end = (meet + j->per_block - 1) / j->per_block * j->per_block;
    shared_end = shared_end < n ? shared_end : n;
    if (mine == 0) {
        /* our blocks but the one the helper began */
        vote_blocks(scores, shared_end, n, n_classes, j->r, j->per_block, j->exp_variant, blocks);
    }
    int theirs = posted ? helper_collect() : frame_share_low(&f);
    ok = mine == 0 && theirs == 0;
    if (ok) {
        /* the end of the helper's last block, then every block in order */
        vote_blocks(scores, meet, shared_end, n_classes, j->r, j->per_block, j->exp_variant,
                    blocks);
        float *sum = out.buf;
        memcpy(sum, blocks, (size_t)n_classes * sizeof *sum);
        for (Py_ssize_t b = 1; b < j->n_blocks; b++) {
            for (Py_ssize_t i = 0; i < n_classes; i++) {
                sum[i] += blocks[b * n_classes + i];
            }
        }
    }
    Py_END_ALLOW_THREADS
    PyMem_RawFree(mem);
    int released = frame_job_release(j);
    PyBuffer_Release(&out);
    if (released < 0) {
        return NULL;
    }
    return PyBool_FromLong(ok);
}
#endif /* SKD_HELPER */

/* Parse (A, n_rows, n) and run `op` on the rows of A, in place. */
static PyObject *run_rows(PyObject *args, void (*op)(float *, Py_ssize_t, Py_ssize_t))
{
    Call call = {.n_args = 1};
    Py_buffer *A = &call.args[0].view;
    Py_ssize_t n_rows, n;
    if (!PyArg_ParseTuple(args, "w*nn", A, &n_rows, &n)) {
        return NULL;
    }
    expect(&call, 0, "A", n_rows * n, sizeof(float));
    if (n < 1) {
        PyErr_SetString(PyExc_ValueError, "need rows of at least one value");
        return finish(&call, 0);
    }
    if (prepare(&call, 0) < 0) {
        return finish(&call, 0);
    }
    Py_BEGIN_ALLOW_THREADS
    op(A->buf, n_rows, n);
    Py_END_ALLOW_THREADS
    return finish(&call, 1);
}

static PyObject *py_shift_rows(PyObject *self, PyObject *args)
{
    return run_rows(args, shift_rows);
}

static PyObject *py_normalise_rows(PyObject *self, PyObject *args)
{
    return run_rows(args, normalise_rows);
}

/* Parse (A, n_rows, n, variant[, portable]): `exp_rows` runs exp_shifted on
 * each row (shifted by 0: the values' exp), else softmax_rows. */
static PyObject *run_exp_rows(PyObject *args, int softmax)
{
    Call call = {.n_args = 1};
    Py_buffer *A = &call.args[0].view;
    Py_ssize_t n_rows, n;
    int variant, portable = 0;
    if (!PyArg_ParseTuple(args, "w*nni|p", A, &n_rows, &n, &variant, &portable)) {
        return NULL;
    }
    expect(&call, 0, "A", n_rows * n, sizeof(float));
    if (n < 1) {
        PyErr_SetString(PyExc_ValueError, "need rows of at least one value");
        return finish(&call, 0);
    }
    if (variant == 0) {
        PyErr_SetString(PyExc_ValueError, "need an exp variant, 1 or 2");
        return finish(&call, 0);
    }
    if (check_exp_variant(variant) < 0 || prepare(&call, 0) < 0) {
        return finish(&call, 0);
    }
    Py_BEGIN_ALLOW_THREADS
    if (softmax) {
        softmax_rows(A->buf, n_rows, n, variant, portable);
    } else {
        for (Py_ssize_t row = 0; row < n_rows; row++) {
            exp_shifted((float *)A->buf + row * n, n, 0.0f, variant, portable);
        }
    }
    Py_END_ALLOW_THREADS
    return finish(&call, 1);
}

static PyObject *py_exp_rows(PyObject *self, PyObject *args)
{
    return run_exp_rows(args, 0);
}

static PyObject *py_softmax_rows(PyObject *self, PyObject *args)
{
    return run_exp_rows(args, 1);
}

static PyObject *py_top_k(PyObject *self, PyObject *args)
{
    Call call = {.n_args = 2};
    Py_buffer *F = &call.args[0].view, *O = &call.args[1].view;
    Py_ssize_t n_rows, n, k;
    int portable = 0;
    if (!PyArg_ParseTuple(args, "y*nnnw*|p", F, &n_rows, &n, &k, O, &portable)) {
        return NULL;
    }
    expect(&call, 0, "F", n_rows * n, sizeof(float));
    expect(&call, 1, "O", n_rows * n, 1);
    if (k < 1 || k >= n || n > UINT32_MAX) {
        PyErr_Format(PyExc_ValueError, "need 1 <= k < n < 2**32, got k=%zd, n=%zd", k, n);
        return finish(&call, 0);
    }
    if (prepare(&call, n * (Py_ssize_t)sizeof(uint32_t)) < 0) {
        return finish(&call, 0);
    }
    Py_BEGIN_ALLOW_THREADS
    top_k(F->buf, n_rows, n, k, call.scratch, portable, O->buf);
    Py_END_ALLOW_THREADS
    return finish(&call, 1);
}

static PyObject *py_pairwise_sum(PyObject *self, PyObject *args)
{
    Call call = {.n_args = 1};
    Py_buffer *a = &call.args[0].view;
    Py_ssize_t n;
    if (!PyArg_ParseTuple(args, "y*n", a, &n)) {
        return NULL;
    }
    expect(&call, 0, "a", n, sizeof(float));
    if (check_lengths(&call) < 0) {
        return finish(&call, 0);
    }
    float total = pairwise_sum(a->buf, n);
    Py_DECREF(finish(&call, 1)); /* None: the buffer released */
    return PyFloat_FromDouble(total);
}

static PyObject *py_floyd_indices(PyObject *self, PyObject *args)
{
    Call call = {.n_args = 3};
    Py_buffer *mix = &call.args[0].view, *seeds = &call.args[1].view, *out = &call.args[2].view;
    Py_ssize_t n_seeds, n_neurons, n_features, c;
    if (!PyArg_ParseTuple(args, "y*y*nnnnw*", mix, seeds, &n_seeds, &n_neurons, &n_features, &c,
                          out)) {
        return NULL;
    }
    expect(&call, 0, "splitmix64", 6, sizeof(uint64_t));
    expect(&call, 1, "seeds", n_seeds, sizeof(uint64_t));
    expect(&call, 2, "out", n_seeds * n_neurons * c, sizeof(int32_t));
    if (n_features < 1 || c < 1 || c > n_features || n_features > INT32_MAX) {
        PyErr_Format(PyExc_ValueError, "need 1 <= c <= n_features < 2**31, got c=%zd,"
                     " n_features=%zd", c, n_features);
        return finish(&call, 0);
    }
    if (prepare(&call, n_features) < 0) {
        return finish(&call, 0);
    }
    const uint64_t *k = mix->buf;
    if (k[3] > 63 || k[4] > 63 || k[5] > 63) {
        PyErr_SetString(PyExc_ValueError, "SplitMix64 shifts must be below 64");
        return finish(&call, 0);
    }
    SplitMix64 constants = {k[0], k[1], k[2], (unsigned)k[3], (unsigned)k[4], (unsigned)k[5]};
    Py_BEGIN_ALLOW_THREADS
    floyd_indices(&constants, seeds->buf, n_seeds, n_neurons, n_features, c, call.scratch,
                  out->buf);
    Py_END_ALLOW_THREADS
    return finish(&call, 1);
}

/* ---- wrappers of the training products ---- */

/* Parse (B, n_rows, n_bits, D, row_scale, has_scale, n_out, bias, has_bias,
 * accumulate, loop, out) and run binary_product; `loop` 1 forces the portable
 * loop, 2 the AVX2 one (for the tests; ValueError where it cannot run). */
static PyObject *py_binary_product(PyObject *self, PyObject *args)
{
    Call call = {.n_args = 5};
    Py_buffer *B = &call.args[0].view, *D = &call.args[1].view, *scale = &call.args[2].view,
              *bias = &call.args[3].view, *out = &call.args[4].view;
    Py_ssize_t n_rows, n_bits, n_out;
    int loop, has_bias, has_scale, accumulate;
    if (!PyArg_ParseTuple(args, "y*nny*y*pny*ppiw*", B, &n_rows, &n_bits, D, scale, &has_scale,
                          &n_out, bias, &has_bias, &accumulate, &loop, out)) {
        return NULL;
    }
    expect(&call, 0, "B", n_rows * ((n_bits + 7) / 8), 1);
    expect(&call, 1, "D", n_bits * n_out, sizeof(float));
    expect(&call, 2, "row_scale", has_scale ? n_bits : 0, sizeof(float));
    expect(&call, 3, "bias", has_bias ? n_out : 0, sizeof(float));
    expect(&call, 4, "out", n_rows * n_out, sizeof(float));
    if (n_rows < 0 || n_bits < 1 || n_out < 0) {
        PyErr_SetString(PyExc_ValueError, "need n_rows >= 0, n_bits >= 1 and n_out >= 0");
        return finish(&call, 0);
    }
    if (loop < PRODUCT_BEST || loop > PRODUCT_AVX2 ||
        (loop == PRODUCT_AVX2 && !binary_product_avx2_available())) {
        PyErr_Format(PyExc_ValueError, "loop %d is not one this machine runs", loop);
        return finish(&call, 0);
    }
    int chosen = product_loop(loop);
    Py_ssize_t code_bytes = code_scratch_bytes(chosen, n_rows, n_bits);
    Py_ssize_t table_bytes = TABLE_GROUPS * GROUP_VALUES * LANES16 * (Py_ssize_t)sizeof(float);
    /* the scratch from a 64-byte boundary (the allocator gives 16): every table
     * row then starts a cache line, and no vector load of the lookups straddles
     * two lines (on the AMD EPYC of docs/results.rst, split loads made the
     * AVX2 products about 1.3 times slower) */
    if (prepare(&call, code_bytes + table_bytes + 64) < 0) {
        return finish(&call, 0);
    }
    char *aligned = (char *)call.scratch + (64 - (uintptr_t)call.scratch % 64);
    void *codes = aligned;
    float *tables = (float *)(aligned + code_bytes);
    Py_BEGIN_ALLOW_THREADS
    binary_product(B->buf, n_rows, n_bits, D->buf, has_scale ? scale->buf : NULL, n_out,
                   has_bias ? bias->buf : NULL, accumulate, chosen, codes, tables,
                   out->buf);
    Py_END_ALLOW_THREADS
    return finish(&call, 1);
}

/* Parse (p, g, minus, has_minus, m, v, n, beta1, c1, beta2, c2, step, eps) and run
 * adam_update. */
static PyObject *py_adam_update(PyObject *self, PyObject *args)
{
    Call call = {.n_args = 5};
    Py_buffer *p = &call.args[0].view, *g = &call.args[1].view, *minus = &call.args[2].view,
              *m = &call.args[3].view, *v = &call.args[4].view;
    Py_ssize_t n;
    int has_minus;
    float beta1, c1, beta2, c2, eps;
    double step;
    if (!PyArg_ParseTuple(args, "w*y*y*pw*w*nffffdf", p, g, minus, &has_minus, m, v, &n,
                          &beta1, &c1, &beta2, &c2, &step, &eps)) {
        return NULL;
    }
    expect(&call, 0, "p", n, sizeof(float));
    expect(&call, 1, "g", n, sizeof(float));
    expect(&call, 2, "minus", has_minus ? n : 0, sizeof(float));
    expect(&call, 3, "m", n, sizeof(float));
    expect(&call, 4, "v", n, sizeof(float));
    if (prepare(&call, 0) < 0) {
        return finish(&call, 0);
    }
    Py_BEGIN_ALLOW_THREADS
    adam_update(p->buf, g->buf, has_minus ? minus->buf : NULL, m->buf, v->buf, n, beta1, c1,
                beta2, c2, step, eps);
    Py_END_ALLOW_THREADS
    return finish(&call, 1);
}

/* Parse (A, n_rows, n, floor, has_floor, peak, total, variant[, portable])
 * and run shift_rows_peak (total: n_rows floats where variant is not 0,
 * else none). */
static PyObject *py_shift_rows_peak(PyObject *self, PyObject *args)
{
    Call call = {.n_args = 4};
    Py_buffer *A = &call.args[0].view, *floor = &call.args[1].view, *peak = &call.args[2].view;
    Py_buffer *total = &call.args[3].view;
    Py_ssize_t n_rows, n;
    int has_floor, variant, portable = 0;
    if (!PyArg_ParseTuple(args, "w*nny*pw*w*i|p", A, &n_rows, &n, floor, &has_floor, peak,
                          total, &variant, &portable)) {
        return NULL;
    }
    expect(&call, 0, "A", n_rows * n, sizeof(float));
    expect(&call, 1, "floor", has_floor ? n_rows : 0, sizeof(float));
    expect(&call, 2, "peak", n_rows, sizeof(float));
    expect(&call, 3, "total", variant ? n_rows : 0, sizeof(float));
    int rows_ok = n >= 1;
    if (!rows_ok) {
        PyErr_Format(PyExc_ValueError, "need rows of at least one value, got n=%zd", n);
    }
    if (!rows_ok || check_exp_variant(variant) < 0 || prepare(&call, 0) < 0) {
        return finish(&call, 0);
    }
    Py_BEGIN_ALLOW_THREADS
    shift_rows_peak(A->buf, n_rows, n, has_floor ? floor->buf : NULL, peak->buf, variant,
                    portable, variant ? total->buf : NULL);
    Py_END_ALLOW_THREADS
    return finish(&call, 1);
}

/* ---- end of the wrappers of the training products ---- */

/* ---- the multi-candidate vote (skdroso._core.kernels.candidate_vote) ---- */

/* f[q, :] += the candidates after the first of every member of `scores`
 * (n_members x n_queries x n_places), in the order of
 * skdroso._core.kernels._candidate_votes_numpy: for each block of
 * member_block members, each member's j-th best place (j = 2..n_candidates,
 * lowest index on ties: numpy's argmax of the row with the earlier
 * candidates set to -inf, NaN first as numpy's) opens the window [place - r,
 * place + r] clipped to the route; a place's coverage adds weights[j - 2]
 * for each window holding it, in the order j, from 0.0f; the block's sum
 * starts as the first member's coverage * score and adds the others' member
 * after member; then f += the block's sum. Every place is visited (a
 * coverage of 0 times a NaN score is NaN, as in numpy). `block` holds
 * n_queries * n_places floats of scratch, `rest` and `coverage` n_places
 * each. */
/* row_argmax of a[0..n) (the first maximum, or the first NaN) in two passes
 * that the compiler vectorises: the maximum, then the lowest index holding
 * it (a min-reduction of indices, without row_argmax's early exit, whose
 * scalar scan cost as much as the rest of the vote). */
SKD_INLINE Py_ssize_t first_argmax(const float *a, Py_ssize_t n)
{
    if (n > INT32_MAX) {
        return row_argmax(a, n);
    }
    float peak = row_max(a, n);
    int32_t first = (int32_t)n, m = (int32_t)n;
    if (peak != peak) {
        for (int32_t i = 0; i < m; i++) {
            int32_t at = a[i] != a[i] ? i : m;
            first = at < first ? at : first;
        }
    } else {
        for (int32_t i = 0; i < m; i++) {
            int32_t at = a[i] == peak ? i : m; /* -0 == +0: the first of either */
            first = at < first ? at : first;
        }
    }
    return first;
}

SKD_CLONES
static void candidate_votes(const float *scores, Py_ssize_t n_members, Py_ssize_t n_queries,
                            Py_ssize_t n_places, Py_ssize_t r, Py_ssize_t n_candidates,
                            const float *weights, Py_ssize_t member_block, float *f,
                            float *block, float *rest, float *coverage)
{
    for (Py_ssize_t lo = 0; lo < n_members; lo += member_block) {
        Py_ssize_t hi = n_members - lo > member_block ? lo + member_block : n_members;
        for (Py_ssize_t d = lo; d < hi; d++) {
            for (Py_ssize_t q = 0; q < n_queries; q++) {
                const float *s = scores + (d * n_queries + q) * n_places;
                float *b = block + q * n_places;
                memcpy(rest, s, (size_t)n_places * sizeof(float));
                memset(coverage, 0, (size_t)n_places * sizeof(float));
                Py_ssize_t place = first_argmax(rest, n_places);
                for (Py_ssize_t j = 1; j < n_candidates; j++) {
                    rest[place] = -INFINITY;
                    place = first_argmax(rest, n_places);
                    Py_ssize_t first = place - r > 0 ? place - r : 0;
                    Py_ssize_t last = place + r < n_places - 1 ? place + r : n_places - 1;
                    float w = weights[j - 1];
                    for (Py_ssize_t i = first; i <= last; i++) {
                        coverage[i] += w;
                    }
                }
                if (d == lo) {
                    for (Py_ssize_t i = 0; i < n_places; i++) {
                        b[i] = coverage[i] * s[i];
                    }
                } else {
                    for (Py_ssize_t i = 0; i < n_places; i++) {
                        b[i] += coverage[i] * s[i];
                    }
                }
            }
        }
        for (Py_ssize_t i = 0; i < n_queries * n_places; i++) {
            f[i] += block[i];
        }
    }
}

/* Parse (scores, n_members, n_queries, n_places, r, n_candidates, weights,
 * member_block, f) and add the candidates' votes into f. */
static PyObject *py_candidate_votes(PyObject *self, PyObject *args)
{
    Call call = {.n_args = 3};
    Py_buffer *scores = &call.args[0].view, *weights = &call.args[1].view, *f = &call.args[2].view;
    Py_ssize_t n_members, n_queries, n_places, r, n_candidates, member_block;
    if (!PyArg_ParseTuple(args, "y*nnnnny*nw*", scores, &n_members, &n_queries, &n_places, &r,
                          &n_candidates, weights, &member_block, f)) {
        return NULL;
    }
    expect(&call, 0, "scores", n_members * n_queries * n_places, sizeof(float));
    expect(&call, 1, "weights", n_candidates - 1, sizeof(float));
    expect(&call, 2, "f", n_queries * n_places, sizeof(float));
    if (n_places < 1 || r < 0 || n_candidates < 2 || n_candidates > n_places ||
        member_block < 1) {
        PyErr_SetString(PyExc_ValueError,
                        "need n_places >= 1, r >= 0, 2 <= n_candidates <= n_places,"
                        " member_block >= 1");
        return finish(&call, 0);
    }
    if (r > n_places) { /* the whole route; place + r cannot overflow */
        r = n_places;
    }
    Py_ssize_t n_block = n_queries * n_places;
    if (prepare(&call, (n_block + 2 * n_places) * (Py_ssize_t)sizeof(float)) < 0) {
        return finish(&call, 0);
    }
    float *block = call.scratch;
    Py_BEGIN_ALLOW_THREADS
    candidate_votes(scores->buf, n_members, n_queries, n_places, r, n_candidates, weights->buf,
                    member_block, f->buf, block, block + n_block, block + n_block + n_places);
    Py_END_ALLOW_THREADS
    return finish(&call, 1);
}

/* ---- end of the multi-candidate vote ---- */

static PyMethodDef methods[] = {
    {"project_one", py_project_one, METH_VARARGS,
     "project_one(X, n_samples, n_features, lanes, c, n_groups, F, path=0): activations, frame"
     " by frame; path 0 this CPU's loop, 1 the portable loop, 2 AVX2 gathers, 3 AVX2 loads"
     " (2 and 3: 1 where the CPU has no AVX2), 4 scalar additions; for the tests."},
    {"project_many", py_project_many, METH_VARARGS,
     "project_many(XT, n_samples, n_features, lanes, c, n_groups, F): activations of a batch"
     " from its transposed pixels, rows padded to a multiple of SAMPLE_BLOCK samples."},
    {"project_tiles", py_project_tiles, METH_VARARGS,
     "project_tiles(XT, n_samples, n_features, steps, offsets, n_groups, g0, g1, F,"
     " portable=False): the activations of project_many for the groups g0..g1-1 from tiles of"
     " TILE_SAMPLES samples, PIXEL_BLOCK pixels a block, for ascending indices; portable: the"
     " compiled loop even where the AVX2 twin would run (for the tests)."},
    {"quad_layout", py_quad_layout, METH_VARARGS,
     "quad_layout(lanes, c, n_groups, n_neurons, n_features, offsets, neurons, steps): the"
     " layout of project_quads (offsets and neurons when steps is empty)."},
    {"project_quads", py_project_quads, METH_VARARGS,
     "project_quads(XT, n_samples, n_features, steps, offsets, neurons, n_groups, F[,"
     " portable]): the batch projection, 4 neurons of similar pixel counts at a time."},
    {"tile_layout", py_tile_layout, METH_VARARGS,
     "tile_layout(lanes, c, n_groups, n_neurons, n_features, offsets, steps): project_tiles'"
     " offsets (steps empty), then its steps, from the lanes of ascending indices."},
    {"logits", py_logits, METH_VARARGS,
     "logits(W, n_members, n_neurons, n_classes, stride, codes, n_samples, scale, bias, out):"
     " (sums of the int8 rows each code selects) * scale + bias; W's rows are stride bytes."},
    {"logits_stream", py_logits_stream, METH_VARARGS,
     "logits_stream(W, n_members, n_neurons, n_classes, stride, codes, n_samples, scale, bias,"
     " out, portable=False): the logits of logits, each code's selected rows read whole (a few"
     " codes); portable forces the portable loop (for the tests)."},
    {"logits_tables", py_logits_tables, METH_VARARGS,
     "logits_tables(W, n_members, n_neurons, n_classes, stride, codes, n_samples, scale, bias,"
     " out, portable=False): the logits of logits from tables of the subset sums of every quad"
     " of neurons (a batch); portable forces the portable loop (for the tests)."},
    {"logits_dot", py_logits_dot, METH_VARARGS,
     "logits_dot(Wp, n_members, n_neurons, n_classes, stride, codes, n_samples, scale, bias,"
     " out): the logits of `logits` from int8 dot products (AVX-512 VNNI); Wp packed as"
     " (n_members, ceil(n_neurons / 4), stride, 4)."},
    {"logits_amx", py_logits_amx, METH_VARARGS,
     "logits_amx(Wp, n_members, n_neurons, n_classes, stride, codes, n_samples, scale, bias,"
     " out): the logits of logits_dot from AMX tiles (its layout)."},
    {"logits_madd", py_logits_madd, METH_VARARGS,
     "logits_madd(Wp, n_members, n_neurons, n_classes, stride, codes, n_samples, scale, bias,"
     " out, portable=False): the logits of logits_dot (its layout) from AVX2's vpmaddubsw and"
     " vpmaddwd; portable forces the portable loop (tests; the loop where AVX2 is missing)."},
    {"amx", py_amx, METH_NOARGS,
     "amx(): whether logits_amx runs here (asks Linux for the tiles' state once)."},
    {"vote_members", py_vote_members, METH_VARARGS,
     "vote_members(scores, n_members, n_queries, n_places, r, block): adds the members'"
     " windowed scores into block."},
    {"normalise_vote_members", py_normalise_vote_members, METH_VARARGS,
     "normalise_vote_members(E, n_members, n_queries, n_places, r, block[, exp_variant,"
     " portable, keep]): each row of E divided by its sum in place (with exp_variant, first"
     " shifted by its maximum and exponentiated: logits in; without keep, E is scratch and"
     " only the windows are divided), then vote_members."},
    {"shift_rows", py_shift_rows, METH_VARARGS,
     "shift_rows(A, n_rows, n): each row minus its maximum, in place."},
    {"exp_rows", py_exp_rows, METH_VARARGS,
     "exp_rows(A, n_rows, n, variant[, portable]): A = exp(A) in place, with the bits of"
     " numpy's own loop (variant 1) or of libm's expf (variant 2)."},
    {"softmax_rows", py_softmax_rows, METH_VARARGS,
     "softmax_rows(A, n_rows, n, variant[, portable]): the softmax of each row of A in place"
     " (shift_rows, exp_rows, normalise_rows in one pass a row)."},
    {"top_k", py_top_k, METH_VARARGS,
     "top_k(F, n_rows, n, k, O, portable=False): O[row] = the k largest of F[row], the lowest"
     " indices first among ties at the k-th; portable forces the portable bit steps (tests)."},
    {"normalise_rows", py_normalise_rows, METH_VARARGS,
     "normalise_rows(A, n_rows, n): each row divided by its sum (numpy's pairwise order),"
     " in place."},
    {"pairwise_sum", py_pairwise_sum, METH_VARARGS,
     "pairwise_sum(a, n): the float32 sum of a, in numpy's pairwise order (for the tests)."},
    {"floyd_indices", py_floyd_indices, METH_VARARGS,
     "floyd_indices(splitmix64, seeds, n_seeds, n_neurons, n_features, c, out): projection"
     " indices; splitmix64 holds (increment, multiplier 1, multiplier 2, shift 1, 2, 3)."},
    {"binary_product", py_binary_product, METH_VARARGS,
     "binary_product(B, n_rows, n_bits, D, row_scale, has_scale, n_out, bias, has_bias,"
     " accumulate, loop, out): out = B @ (D * row_scale[:, None]) (+ bias; + out with"
     " accumulate) for B binary, packed 8 bits a byte, by subset sums of D's rows; loop 0"
     " the best this machine runs, 1 the portable one, 2 the AVX2 one."},
    {"adam_update", py_adam_update, METH_VARARGS,
     "adam_update(p, g, minus, has_minus, m, v, n, beta1, c1, beta2, c2, step, eps): one Adam"
     " step in place, on the gradient g (- minus)."},
    {"shift_rows_peak", py_shift_rows_peak, METH_VARARGS,
     "shift_rows_peak(A, n_rows, n, floor, has_floor, peak, total, variant[, portable]):"
     " peak = each row's maximum (at least floor), subtracted from the row in place; with"
     " variant, the row's exp and total = its sum too."},
#ifdef SKD_HELPER
    {"frame_vote_pair", py_frame_vote_pair, METH_VARARGS,
     "frame_vote_pair(args, out): frame_vote(*args) of every member, shared with the module's"
     " helper thread, the blocks summed into out; True, or False where an activation is not"
     " finite"},
#endif
    {"frame_vote", py_frame_vote, METH_VARARGS,
     "frame_vote(x, n_features, lanes, c, n_groups, first, n_members, n_neurons, k, W,"
     " n_classes, stride, scale, bias, r, per_block, exp_variant, stream, defer, pending,"
     " blocks): one frame's projection, codes, logits, softmax and vote by blocks of members,"
     " in one call (the first defer members' logits to pending, not voted); False where an"
     " activation is not finite."},
    {"candidate_votes", py_candidate_votes, METH_VARARGS,
     "candidate_votes(scores, n_members, n_queries, n_places, r, n_candidates, weights,"
     " member_block, f): adds every member's candidates after the first, each with its window"
     " and weight, into f (the multi-candidate vote less the range vote)."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "skdroso._core._ckernels",
    "Compiled inner loops of fly inference (see skdroso/_core/kernels.py).", -1, methods,
};

PyMODINIT_FUNC PyInit__ckernels(void)
{
    PyObject *m = PyModule_Create(&module);
    if (m != NULL && (PyModule_AddIntConstant(m, "LANES", LANES) < 0 ||
                      PyModule_AddIntConstant(m, "ROW_ALIGN", NARROW) < 0 ||
                      PyModule_AddIntConstant(m, "SAMPLE_BLOCK", SAMPLE_BLOCK) < 0 ||
                      PyModule_AddIntConstant(m, "TILE_SAMPLES", TILE_SAMPLES) < 0 ||
                      PyModule_AddIntConstant(m, "TILES", has_tiles()) < 0 ||
                      PyModule_AddIntConstant(m, "PIXEL_BLOCK", PIXEL_BLOCK) < 0 ||
                      PyModule_AddIntConstant(m, "QUAD_BLOCK", QUAD_BLOCK) < 0 ||
                      PyModule_AddIntConstant(m, "QUADS", has_quads()) < 0 ||
                      PyModule_AddIntConstant(m, "DOT", has_dot()) < 0 ||
                      PyModule_AddIntConstant(m, "MADD", has_madd()) < 0 ||
                      PyModule_AddIntConstant(m, "STREAM", has_madd()) < 0 ||
                      PyModule_AddIntConstant(m, "FRAME_PATH", frame_path()) < 0 ||
                      PyModule_AddIntConstant(m, "GROUP_BITS", GROUP_BITS) < 0 ||
                      PyModule_AddIntConstant(m, "AVX512_PRODUCT", binary_product_avx512_used()) < 0 ||
                      PyModule_AddIntConstant(m, "AVX2_PRODUCT", binary_product_avx2_available()) < 0)) {
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
