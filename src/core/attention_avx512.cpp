// AVX-512 forms of the attention inner loops (compiled with -mavx512f and friends, this file only;
// called only when the CPU has AVX-512 and head_dim is a multiple of 16). On CPUs with full-width
// zmm units this doubles the FMA rate of the AVX2 form.
//
// A score is one FMA chain over the dims, 16 at a time, whose 16 lanes are then summed in a fixed
// tree (tree_sum). Reducing each score alone cost as many instructions as its dot product
// (extracts, shuffles, adds and a scalar store per score), so the kernels run 16 chains at once
// (16 keys of one query, 8 of two or 4 of four) and sum them together with sum16's shuffle network,
// 45 instructions for 16 scores, which gives every lane tree_sum's bits. So a score depends on
// neither its neighbours nor its place in the key list, in any of the kernels.
// A weighted sum is one FMA chain per dim over the keys in order, started from out: a sum over a
// key list in pieces, in order, has the bits of one call over the whole list. Results never
// depend on threads.
#include <cmath>

#include "core/attention.h"

#if defined(BH07_HAVE_AVX512_TU)
#include "core/avx512_intrin.h"
#include "core/exp_avx512.h"

namespace bh07::attention_detail {

namespace {

// a's 16 lanes summed: lanes l and l + 8, then l and l + 4, l and l + 2, l and l + 1.
inline float tree_sum(__m512 a) {
    const __m256 hi = _mm256_castpd_ps(_mm512_extractf64x4_pd(_mm512_castps_pd(a), 1));
    const __m256 h = _mm256_add_ps(_mm512_castps512_ps256(a), hi);
    const __m128 f = _mm_add_ps(_mm256_castps256_ps128(h), _mm256_extractf128_ps(h, 1));
    const __m128 t = _mm_add_ps(f, _mm_movehl_ps(f, f));
    return _mm_cvtss_f32(_mm_add_ss(t, _mm_movehdup_ps(t)));
}

// Lane s of the result is tree_sum(x[s]): the same pairs added at each level, 16 vectors at a
// time (two shuffles and an add per pair of vectors). The last level leaves lane 4c + t holding
// the sum of its input 4t + c, so the inputs go in transposed.
inline __m512 sum16(const __m512 *x) {
    __m512 c[8], e[4], g[2];
    for (int k = 0; k < 8; ++k) {  // l + (l + 8): 128-bit chunks 0 + 2 and 1 + 3
        const __m512 a = x[(2 * k) % 4 * 4 + (2 * k) / 4],
                     b = x[(2 * k + 1) % 4 * 4 + (2 * k + 1) / 4];
        c[k] = _mm512_add_ps(_mm512_shuffle_f32x4(a, b, 0x44), _mm512_shuffle_f32x4(a, b, 0xee));
    }
    for (int m = 0; m < 4; ++m)  // l + (l + 4): chunks 0 + 1
        e[m] = _mm512_add_ps(_mm512_shuffle_f32x4(c[2 * m], c[2 * m + 1], 0x88),
                             _mm512_shuffle_f32x4(c[2 * m], c[2 * m + 1], 0xdd));
    for (int p = 0; p < 2; ++p)  // l + (l + 2) within each chunk
        g[p] = _mm512_add_ps(_mm512_shuffle_ps(e[2 * p], e[2 * p + 1], 0x44),
                             _mm512_shuffle_ps(e[2 * p], e[2 * p + 1], 0xee));
    return _mm512_add_ps(_mm512_shuffle_ps(g[0], g[1], 0x88),  // l + (l + 1)
                         _mm512_shuffle_ps(g[0], g[1], 0xdd));
}

// A 512-bit load kept in a register. GCC otherwise folds a load into every FMA that uses it, and
// this Zen 5 EPYC loads one zmm a cycle: a V row feeding two queries' FMAs from memory ran at half
// the FMA rate (3.3 against 6.1 G FMA a second on one core, /tmp microbenchmark).
inline __m512 load_once(const float *p) {
    __m512 x = _mm512_loadu_ps(p);
    __asm__("" : "+v"(x));
    return x;
}

// One score's chain: sum over i of q[i .. i + 16) * k[i .. i + 16), in dim order.
inline __m512 dot_chain(const float *q, const float *k, int head_dim) {
    __m512 a = _mm512_setzero_ps();
    for (int i = 0; i < head_dim; i += 16)
        a = _mm512_fmadd_ps(_mm512_loadu_ps(q + i), _mm512_loadu_ps(k + i), a);
    return a;
}

// out[0 .. 16V) += sum_j p[j] v_j for NQ queries over the same keys: 16V x NQ chains, each
// started from out and running over the keys in order; every V load feeds every query.
template <int V, int NQ>
void weighted_block(float *const *out, const float *const *p, const float *v, size_t vs,
                    const int32_t *keys, int n) {
    __m512 a[NQ][V];
    for (int r = 0; r < NQ; ++r)
        for (int t = 0; t < V; ++t) a[r][t] = _mm512_loadu_ps(out[r] + 16 * t);
    for (int j = 0; j < n; ++j) {
        const float *vr = v + size_t(keys[j]) * vs;
        __m512 pj[NQ];
        for (int r = 0; r < NQ; ++r) pj[r] = _mm512_set1_ps(p[r][j]);
        for (int t = 0; t < V; ++t) {
            const __m512 x = NQ > 1 ? load_once(vr + 16 * t) : _mm512_loadu_ps(vr + 16 * t);
            for (int r = 0; r < NQ; ++r) a[r][t] = _mm512_fmadd_ps(pj[r], x, a[r][t]);
        }
    }
    for (int r = 0; r < NQ; ++r)
        for (int t = 0; t < V; ++t) _mm512_storeu_ps(out[r] + 16 * t, a[r][t]);
}

// weighted_block over a whole head from dim d: passes of 16V dims, then of half as many, down to
// 16 (at most 16 chains: 128 dims for one or two queries, 64 for four).
template <int V, int NQ>
void weighted_rows(float *const *out, const float *const *p, const float *v, size_t vs,
                   const int32_t *keys, int n, int d, int head_dim) {
    float *o[NQ];
    for (; d + 16 * V <= head_dim; d += 16 * V) {
        for (int r = 0; r < NQ; ++r) o[r] = out[r] + d;
        weighted_block<V, NQ>(o, p, v + d, vs, keys, n);
    }
    if constexpr (V > 1) weighted_rows<V / 2, NQ>(out, p, v, vs, keys, n, d, head_dim);
}

}  // namespace

// Three passes (max, exp and sum, scale), 16 scores at a time and a masked tail; the sum in 16
// lanes, reduced in _mm512_reduce_add_ps's fixed order.
void softmax_avx512(float *s, int n) {
    const int full = n / 16 * 16;
    const __mmask16 tail = __mmask16((1u << (n - full)) - 1u);
    __m512 mx = _mm512_set1_ps(-INFINITY);
    for (int j = 0; j < full; j += 16) mx = _mm512_max_ps(mx, _mm512_loadu_ps(s + j));
    if (tail)
        mx = _mm512_max_ps(mx, _mm512_mask_loadu_ps(_mm512_set1_ps(-INFINITY), tail, s + full));
    const __m512 m = _mm512_set1_ps(_mm512_reduce_max_ps(mx));
    __m512 sum = _mm512_setzero_ps();
    for (int j = 0; j < full; j += 16) {
        const __m512 e = exp_nonpositive_avx512(_mm512_sub_ps(_mm512_loadu_ps(s + j), m));
        _mm512_storeu_ps(s + j, e);
        sum = _mm512_add_ps(sum, e);
    }
    if (tail) {
        const __m512 e =
            exp_nonpositive_avx512(_mm512_sub_ps(_mm512_maskz_loadu_ps(tail, s + full), m));
        _mm512_mask_storeu_ps(s + full, tail, e);
        sum = _mm512_mask_add_ps(sum, tail, sum, e);
    }
    const __m512 inv = _mm512_set1_ps(n > 0 ? 1.0f / _mm512_reduce_add_ps(sum) : 0.0f);
    for (int j = 0; j < full; j += 16)
        _mm512_storeu_ps(s + j, _mm512_mul_ps(_mm512_loadu_ps(s + j), inv));
    if (tail)
        _mm512_mask_storeu_ps(s + full, tail,
                              _mm512_mul_ps(_mm512_maskz_loadu_ps(tail, s + full), inv));
}

// 16 keys at a time (16 chains, summed by sum16), then one at a time.
void scores_avx512(float *scores, const float *q, const float *k, size_t ks, const int32_t *keys,
                   int n, int head_dim, float scale) {
    const __m512 sc = _mm512_set1_ps(scale);
    int j = 0;
    for (; j + 16 <= n; j += 16) {
        const float *kr[16];
        for (int t = 0; t < 16; ++t) kr[t] = k + size_t(keys[j + t]) * ks;
        __m512 a[16];
        for (int t = 0; t < 16; ++t) a[t] = _mm512_setzero_ps();
        for (int i = 0; i < head_dim; i += 16) {
            const __m512 qv = _mm512_loadu_ps(q + i);
            for (int t = 0; t < 16; ++t)
                a[t] = _mm512_fmadd_ps(qv, _mm512_loadu_ps(kr[t] + i), a[t]);
        }
        _mm512_storeu_ps(scores + j, _mm512_mul_ps(sum16(a), sc));
    }
    for (; j < n; ++j)
        scores[j] = tree_sum(dot_chain(q, k + size_t(keys[j]) * ks, head_dim)) * scale;
}

void weighted_sum_avx512(float *out, const float *p, const float *v, size_t vs, const int32_t *keys,
                         int n, int head_dim) {
    weighted_rows<8, 1>(&out, &p, v, vs, keys, n, 0, head_dim);
}

// scores_avx512 for two queries: 8 keys of both at a time (16 chains, one sum16), then one key at
// a time; every K load feeds both queries.
void scores_pair_avx512(float *s0, float *s1, const float *q0, const float *q1, const float *k,
                        size_t ks, const int32_t *keys, int n, int head_dim, float scale) {
    const __m512 sc = _mm512_set1_ps(scale);
    int j = 0;
    for (; j + 8 <= n; j += 8) {
        const float *kr[8];
        for (int t = 0; t < 8; ++t) kr[t] = k + size_t(keys[j + t]) * ks;
        __m512 a[16];  // query 0's eight keys, then query 1's
        for (int t = 0; t < 16; ++t) a[t] = _mm512_setzero_ps();
        for (int i = 0; i < head_dim; i += 16) {
            const __m512 x0 = _mm512_loadu_ps(q0 + i), x1 = _mm512_loadu_ps(q1 + i);
            for (int t = 0; t < 8; ++t) {
                const __m512 kv = load_once(kr[t] + i);
                a[t] = _mm512_fmadd_ps(x0, kv, a[t]);
                a[8 + t] = _mm512_fmadd_ps(x1, kv, a[8 + t]);
            }
        }
        const __m512 r = _mm512_mul_ps(sum16(a), sc);
        _mm256_storeu_ps(s0 + j, _mm512_castps512_ps256(r));
        _mm256_storeu_ps(s1 + j, _mm256_castpd_ps(_mm512_extractf64x4_pd(_mm512_castps_pd(r), 1)));
    }
    for (; j < n; ++j) {
        const float *kr = k + size_t(keys[j]) * ks;
        s0[j] = tree_sum(dot_chain(q0, kr, head_dim)) * scale;
        s1[j] = tree_sum(dot_chain(q1, kr, head_dim)) * scale;
    }
}

// weighted_sum_avx512 for two queries: each output the same chain, so the same bits; every V load
// feeds both.
void weighted_sum_pair_avx512(float *out0, float *out1, const float *p0, const float *p1,
                              const float *v, size_t vs, const int32_t *keys, int n, int head_dim) {
    float *const out[2] = {out0, out1};
    const float *const p[2] = {p0, p1};
    weighted_rows<8, 2>(out, p, v, vs, keys, n, 0, head_dim);
}

// scores_avx512 for four queries: 4 keys of all four at a time (16 chains, one sum16), then one key
// at a time; every K and q load feeds four FMAs.
void scores_quad_avx512(float *const *s, const float *const *q, const float *k, size_t ks,
                        const int32_t *keys, int n, int head_dim, float scale) {
    const __m512 sc = _mm512_set1_ps(scale);
    int j = 0;
    for (; j + 4 <= n; j += 4) {
        const float *kr[4];
        for (int t = 0; t < 4; ++t) kr[t] = k + size_t(keys[j + t]) * ks;
        __m512 a[16];  // query r's four keys at 4r
        for (int t = 0; t < 16; ++t) a[t] = _mm512_setzero_ps();
        for (int i = 0; i < head_dim; i += 16) {
            __m512 kv[4];
            for (int t = 0; t < 4; ++t) kv[t] = load_once(kr[t] + i);
            for (int r = 0; r < 4; ++r) {
                const __m512 x = load_once(q[r] + i);
                for (int t = 0; t < 4; ++t) a[4 * r + t] = _mm512_fmadd_ps(x, kv[t], a[4 * r + t]);
            }
        }
        const __m512 sum = _mm512_mul_ps(sum16(a), sc);
        _mm_storeu_ps(s[0] + j, _mm512_castps512_ps128(sum));  // constant lanes: an immediate
        _mm_storeu_ps(s[1] + j, _mm512_extractf32x4_ps(sum, 1));
        _mm_storeu_ps(s[2] + j, _mm512_extractf32x4_ps(sum, 2));
        _mm_storeu_ps(s[3] + j, _mm512_extractf32x4_ps(sum, 3));
    }
    for (; j < n; ++j)
        for (int r = 0; r < 4; ++r)
            s[r][j] = tree_sum(dot_chain(q[r], k + size_t(keys[j]) * ks, head_dim)) * scale;
}

// weighted_sum_avx512 for four queries: each output the same chain, so the same bits; every V load
// feeds four.
void weighted_sum_quad_avx512(float *const *out, const float *const *p, const float *v, size_t vs,
                              const int32_t *keys, int n, int head_dim) {
    weighted_rows<4, 4>(out, p, v, vs, keys, n, 0, head_dim);
}

// The lane kernels: up to 16 queries of one kv head (its query heads of several rows) as the 16
// lanes of a zmm, over 16 consecutive slots at a time, each key element broadcast to every lane.
// The pair and quad kernels above feed each 64-byte K or V load to two or four FMAs and sum 16
// lanes per score; here each 4-byte broadcast feeds an FMA of 16 queries and a score needs no
// lane sum (a microbenchmark of scores from L1, one Zen 5 core: 41 G multiply-adds a second for
// the pair kernel, 77 here). A lane's every result is its own chain, in dim order for a score and
// in slot order for a softmax sum and a weighted sum, so it depends on neither the other lanes nor
// the slots computed beside its keys (a slot not among them adds exact zeros).

namespace {
template <int D>
void lane_scores_block(float *s, const float *qt, const float *k, float scale, const char *ahead) {
    __m512 a[16];
#pragma GCC unroll 16
    for (int t = 0; t < 16; ++t) a[t] = _mm512_setzero_ps();
    for (int d = 0; d < D; ++d) {
        if (ahead) _mm_prefetch(ahead + 64 * d, _MM_HINT_T0);
        const __m512 q = _mm512_loadu_ps(qt + 16 * d);
#pragma GCC unroll 16
        for (int t = 0; t < 16; ++t) a[t] = _mm512_fmadd_ps(_mm512_set1_ps(k[t * D + d]), q, a[t]);
    }
    const __m512 sc = _mm512_set1_ps(scale);
#pragma GCC unroll 16
    for (int t = 0; t < 16; ++t) _mm512_storeu_ps(s + 16 * t, _mm512_mul_ps(a[t], sc));
}
}  // namespace

bool lane_scores_compiled(int head_dim) {
    return with_lane_dim(head_dim, [](auto) {});
}

void lane_scores_avx512(float *s, const float *qt, const float *k, int head_dim, float scale,
                        const float *ahead) {
    const char *pf = reinterpret_cast<const char *>(ahead);
    if (with_lane_dim(head_dim,
                      [&](auto D) { lane_scores_block<decltype(D)::value>(s, qt, k, scale, pf); }))
        return;
    // Any other head_dim (the dispatch does not send one: lane_scores_compiled), the same chains.
    for (int t = 0; t < 16; ++t) {
        __m512 a = _mm512_setzero_ps();
        for (int d = 0; d < head_dim; ++d)
            a = _mm512_fmadd_ps(_mm512_set1_ps(k[size_t(t) * head_dim + d]),
                                _mm512_loadu_ps(qt + 16 * d), a);
        _mm512_storeu_ps(s + 16 * t, _mm512_mul_ps(a, _mm512_set1_ps(scale)));
    }
}

namespace {
// x[0 .. 16) as rows of a 16 x 16 matrix, transposed in place: 64 shuffles where 256 scalar moves
// with a 64-byte stride went before (the lane path's query and output transposes were half its
// task code, 2 % of a q8_0 denoising step).
inline void transpose16(__m512 *x) {
    __m512 t[16], u[16];
    for (int i = 0; i < 8; ++i) {  // pairs of rows: a0 b0 a1 b1 | a4 b4 ... and a2 b2 a3 b3 | ...
        t[2 * i] = _mm512_unpacklo_ps(x[2 * i], x[2 * i + 1]);
        t[2 * i + 1] = _mm512_unpackhi_ps(x[2 * i], x[2 * i + 1]);
    }
    for (int i = 0; i < 4; ++i) {  // fours of rows: a0 b0 c0 d0 | a4 b4 c4 d4 | ...
        u[4 * i] = _mm512_shuffle_ps(t[4 * i], t[4 * i + 2], 0x44);
        u[4 * i + 1] = _mm512_shuffle_ps(t[4 * i], t[4 * i + 2], 0xee);
        u[4 * i + 2] = _mm512_shuffle_ps(t[4 * i + 1], t[4 * i + 3], 0x44);
        u[4 * i + 3] = _mm512_shuffle_ps(t[4 * i + 1], t[4 * i + 3], 0xee);
    }
    for (int i = 0; i < 4; ++i) {  // eights: the 128-bit chunks 0, 2 and 1, 3 of two fours
        t[i] = _mm512_shuffle_f32x4(u[i], u[i + 4], 0x88);
        t[i + 4] = _mm512_shuffle_f32x4(u[i], u[i + 4], 0xdd);
        t[i + 8] = _mm512_shuffle_f32x4(u[i + 8], u[i + 12], 0x88);
        t[i + 12] = _mm512_shuffle_f32x4(u[i + 8], u[i + 12], 0xdd);
    }
    for (int i = 0; i < 8; ++i) {  // all sixteen
        x[i] = _mm512_shuffle_f32x4(t[i], t[i + 8], 0x88);
        x[i + 8] = _mm512_shuffle_f32x4(t[i], t[i + 8], 0xdd);
    }
}
}  // namespace

void lane_gather_avx512(float *qt, const float *const *rows, int n, int head_dim) {
    for (int d0 = 0; d0 < head_dim; d0 += 16) {
        __m512 x[16];
        for (int l = 0; l < 16; ++l)
            x[l] = l < n ? _mm512_loadu_ps(rows[l] + d0) : _mm512_setzero_ps();
        transpose16(x);
        for (int t = 0; t < 16; ++t) _mm512_storeu_ps(qt + 16 * (d0 + t), x[t]);
    }
}

void lane_scatter_avx512(float *const *rows, int n, const float *out_t, int head_dim) {
    for (int d0 = 0; d0 < head_dim; d0 += 16) {
        __m512 x[16];
        for (int t = 0; t < 16; ++t) x[t] = _mm512_loadu_ps(out_t + 16 * (d0 + t));
        transpose16(x);
        for (int l = 0; l < n; ++l) _mm512_storeu_ps(rows[l] + d0, x[l]);
    }
}

void lane_softmax_avx512(float *s, const uint16_t *lanes, int n) {
    __m512 mx = _mm512_set1_ps(-INFINITY);
    for (int j = 0; j < n; ++j)
        if (lanes[j]) mx = _mm512_mask_max_ps(mx, lanes[j], mx, _mm512_loadu_ps(s + 16 * j));
    __m512 sum = _mm512_setzero_ps();
    for (int j = 0; j < n; ++j) {
        if (!lanes[j]) continue;
        const __m512 e = _mm512_maskz_mov_ps(
            lanes[j], exp_nonpositive_avx512(_mm512_sub_ps(_mm512_loadu_ps(s + 16 * j), mx)));
        _mm512_storeu_ps(s + 16 * j, e);
        sum = _mm512_add_ps(sum, e);
    }
    // 1 / sum, 0 for a lane without keys, NaN for a NaN sum (a NaN score makes its row NaN).
    const __m512 inv = _mm512_maskz_div_ps(
        _mm512_cmp_ps_mask(sum, _mm512_setzero_ps(), _CMP_NEQ_UQ), _mm512_set1_ps(1.0f), sum);
    for (int j = 0; j < n; ++j)
        if (lanes[j]) _mm512_storeu_ps(s + 16 * j, _mm512_mul_ps(_mm512_loadu_ps(s + 16 * j), inv));
}

void lane_weighted_sum_avx512(float *out_t, const float *p, const float *v, const uint16_t *lanes,
                              int n, int head_dim, const float *ahead, int ahead_slots) {
    // The n rows' lines, one per (dim pass, slot); ahead's, ahead_slots rows, spread over them.
    const char *pf = reinterpret_cast<const char *>(ahead);
    const int pf_lines = ahead ? ahead_slots * head_dim / 16 : 0;
    int line = 0;
    for (int d0 = 0; d0 < head_dim; d0 += 16) {
        __m512 a[16];
#pragma GCC unroll 16
        for (int t = 0; t < 16; ++t) a[t] = _mm512_loadu_ps(out_t + 16 * (d0 + t));
        for (int j = 0; j < n; ++j) {
            if (line < pf_lines) _mm_prefetch(pf + 64 * size_t(line++), _MM_HINT_T0);
            if (!lanes[j]) continue;
            const __m512 pj = _mm512_loadu_ps(p + 16 * j);
            const float *vr = v + size_t(j) * head_dim + d0;
#pragma GCC unroll 16
            for (int t = 0; t < 16; ++t) a[t] = _mm512_fmadd_ps(_mm512_set1_ps(vr[t]), pj, a[t]);
        }
#pragma GCC unroll 16
        for (int t = 0; t < 16; ++t) _mm512_storeu_ps(out_t + 16 * (d0 + t), a[t]);
    }
}

}  // namespace bh07::attention_detail
#endif  // BH07_HAVE_AVX512_TU (kernels_absent.cpp stands in without it)
