// AVX2 int8 GEMM tile for q8_0 / q4_0 weights against activations quantised per row, and the
// activations' quantisation itself. Compiled with
// -mavx2 -mfma -mf16c (this file only) and called only when the CPU has AVX2 and FMA (every such
// x86-64 also has F16C).
//
// Register block: 2 activation rows x 4 weight rows. Per 32-value block: |x| and sign(w, x) feed
// maddubs (unsigned x signed bytes -> int16 pairs, exact since |x|, |w| <= 127), madd sums pairs to
// 8 int32 lanes, and one FMA adds them, scaled by d_w * d_x, to a float accumulator. The 8 lanes
// are summed in a fixed order at the end. q4_k (BlockQ4KSub rows) adds its min term per block to
// a scalar accumulator beside them.
#include <type_traits>

#include "core/quant.h"

#if defined(BH07_HAVE_AVX2_TU)
#include <immintrin.h>

namespace bh07::quant_detail {

namespace {

inline float hsum(__m256 v) {
    __m128 lo = _mm256_castps256_ps128(v), hi = _mm256_extractf128_ps(v, 1);
    lo = _mm_add_ps(lo, hi);
    lo = _mm_add_ps(lo, _mm_movehl_ps(lo, lo));
    lo = _mm_add_ss(lo, _mm_movehdup_ps(lo));
    return _mm_cvtss_f32(lo);
}

inline __m256i load_q(const BlockQ8_0 &b) {
    return _mm256_loadu_si256(reinterpret_cast<const __m256i *>(b.q));
}
inline __m256i load_q(const BlockQ4_0 &b) {
    const __m128i packed = _mm_loadu_si128(reinterpret_cast<const __m128i *>(b.qs));
    // bytes 0..15: low nibbles (elements 0..15); bytes 16..31: high nibbles (elements 16..31)
    const __m256i both = _mm256_set_m128i(_mm_srli_epi16(packed, 4), packed);
    return _mm256_sub_epi8(_mm256_and_si256(both, _mm256_set1_epi8(0x0f)), _mm256_set1_epi8(8));
}
inline __m256i load_q(const BlockQ4KSub &b) {  // q4_0's nibble order, without the offset
    const __m128i packed = _mm_loadu_si128(reinterpret_cast<const __m128i *>(b.qs));
    const __m256i both = _mm256_set_m128i(_mm_srli_epi16(packed, 4), packed);
    return _mm256_and_si256(both, _mm256_set1_epi8(0x0f));
}
template <class Block>
inline float scale(const Block &b) {
    return _cvtsh_ss(b.d);
}
inline float scale(const BlockQ4KSub &b) {
    return b.d;
}
// q4_k's min term of one block, - m * sum(x) = m * neg_sum (none for q8_0/q4_0), added to the
// scalar accumulator acc.
template <class Block>
inline void add_min(float &acc, const Block &b, int32_t neg_sum, float dx) {
    if constexpr (std::is_same_v<Block, BlockQ4KSub>) acc += float(neg_sum) * (b.m * dx);
}

// 8 int32 lanes of sum(x * w) over one block, x given as |x| and its sign source.
inline __m256 block_dot(__m256i ax, __m256i x, __m256i w) {
    const __m256i p = _mm256_maddubs_epi16(ax, _mm256_sign_epi8(w, x));
    return _mm256_cvtepi32_ps(_mm256_madd_epi16(p, _mm256_set1_epi16(1)));
}

template <class Block>
void tile(float *y, const ActRows &x, const Block *w, const float *bias, int M, int N, int n0,
          int n1) {
    const int nb = x.K / kQBlock;
    int m = 0;
    for (; m + 2 <= M; m += 2) {
        const float *d0 = x.d(m), *d1 = x.d(m + 1);
        const int32_t *s0 = x.neg_sums(m), *s1 = x.neg_sums(m + 1);
        const int8_t *q0 = x.q(m), *q1 = x.q(m + 1);
        int n = n0;
        for (; n + 4 <= n1; n += 4) {
            const Block *wr[4] = {w + size_t(n) * nb, w + size_t(n + 1) * nb,
                                  w + size_t(n + 2) * nb, w + size_t(n + 3) * nb};
            __m256 acc[2][4];
            float mins[2][4] = {};
            for (int c = 0; c < 4; ++c) acc[0][c] = acc[1][c] = _mm256_setzero_ps();
            for (int b = 0; b < nb; ++b) {
                const __m256i x0 =
                    _mm256_loadu_si256(reinterpret_cast<const __m256i *>(q0 + b * kQBlock));
                const __m256i x1 =
                    _mm256_loadu_si256(reinterpret_cast<const __m256i *>(q1 + b * kQBlock));
                const __m256i a0 = _mm256_sign_epi8(x0, x0), a1 = _mm256_sign_epi8(x1, x1);
                for (int c = 0; c < 4; ++c) {
                    const __m256i wq = load_q(wr[c][b]);
                    const float dw = scale(wr[c][b]);
                    acc[0][c] = _mm256_fmadd_ps(block_dot(a0, x0, wq), _mm256_set1_ps(dw * d0[b]),
                                                acc[0][c]);
                    acc[1][c] = _mm256_fmadd_ps(block_dot(a1, x1, wq), _mm256_set1_ps(dw * d1[b]),
                                                acc[1][c]);
                    add_min(mins[0][c], wr[c][b], s0[b], d0[b]);
                    add_min(mins[1][c], wr[c][b], s1[b], d1[b]);
                }
            }
            for (int c = 0; c < 4; ++c) {
                const float bb = bias ? bias[n + c] : 0.0f;
                y[size_t(m) * N + n + c] = hsum(acc[0][c]) + mins[0][c] + bb;
                y[size_t(m + 1) * N + n + c] = hsum(acc[1][c]) + mins[1][c] + bb;
            }
        }
        for (; n < n1; ++n) {
            const Block *wr = w + size_t(n) * nb;
            __m256 acc0 = _mm256_setzero_ps(), acc1 = _mm256_setzero_ps();
            float min0 = 0.0f, min1 = 0.0f;
            for (int b = 0; b < nb; ++b) {
                const __m256i x0 =
                    _mm256_loadu_si256(reinterpret_cast<const __m256i *>(q0 + b * kQBlock));
                const __m256i x1 =
                    _mm256_loadu_si256(reinterpret_cast<const __m256i *>(q1 + b * kQBlock));
                const __m256i wq = load_q(wr[b]);
                const float dw = scale(wr[b]);
                acc0 = _mm256_fmadd_ps(block_dot(_mm256_sign_epi8(x0, x0), x0, wq),
                                       _mm256_set1_ps(dw * d0[b]), acc0);
                acc1 = _mm256_fmadd_ps(block_dot(_mm256_sign_epi8(x1, x1), x1, wq),
                                       _mm256_set1_ps(dw * d1[b]), acc1);
                add_min(min0, wr[b], s0[b], d0[b]);
                add_min(min1, wr[b], s1[b], d1[b]);
            }
            const float bb = bias ? bias[n] : 0.0f;
            y[size_t(m) * N + n] = hsum(acc0) + min0 + bb;
            y[size_t(m + 1) * N + n] = hsum(acc1) + min1 + bb;
        }
    }
    for (; m < M; ++m) {  // last odd row: 1 x 4 block
        const float *d0 = x.d(m);
        const int32_t *s0 = x.neg_sums(m);
        const int8_t *q0 = x.q(m);
        int n = n0;
        for (; n < n1; ++n) {
            const Block *wr = w + size_t(n) * nb;
            __m256 acc = _mm256_setzero_ps();
            float min0 = 0.0f;
            for (int b = 0; b < nb; ++b) {
                const __m256i x0 =
                    _mm256_loadu_si256(reinterpret_cast<const __m256i *>(q0 + b * kQBlock));
                acc = _mm256_fmadd_ps(block_dot(_mm256_sign_epi8(x0, x0), x0, load_q(wr[b])),
                                      _mm256_set1_ps(scale(wr[b]) * d0[b]), acc);
                add_min(min0, wr[b], s0[b], d0[b]);
            }
            y[size_t(m) * N + n] = hsum(acc) + min0 + (bias ? bias[n] : 0.0f);
        }
    }
}

}  // namespace

// The same arithmetic as quantize_activation_row (amax / 127, x * (127 / amax) rounded to nearest
// even), 32 values at a time, so both give identical bytes.
void quantize_activation_row_avx2(const float *x, int K, float *d, int32_t *neg_sums, int8_t *q,
                                  int step, int q_step) {
    const __m256 sign = _mm256_set1_ps(-0.0f);
    for (int b = 0; b < K / kQBlock; ++b) {
        const float *xb = x + b * kQBlock;
        __m256 v[4], m = _mm256_setzero_ps();
        for (int i = 0; i < 4; ++i) {
            v[i] = _mm256_loadu_ps(xb + 8 * i);
            m = _mm256_max_ps(m, _mm256_andnot_ps(sign, v[i]));
        }
        __m128 h = _mm_max_ps(_mm256_castps256_ps128(m), _mm256_extractf128_ps(m, 1));
        h = _mm_max_ps(h, _mm_movehl_ps(h, h));
        h = _mm_max_ss(h, _mm_movehdup_ps(h));
        const float amax = _mm_cvtss_f32(h);
        d[size_t(b) * step] = amax / 127.0f;
        const __m256 id = _mm256_set1_ps(amax != 0.0f ? 127.0f / amax : 0.0f);
        __m256i n[4];
        for (int i = 0; i < 4; ++i) n[i] = _mm256_cvtps_epi32(_mm256_mul_ps(v[i], id));
        // Pack to bytes; packs works per 128-bit lane, the permute puts the 32 values in order.
        const __m256i w01 = _mm256_packs_epi32(n[0], n[1]), w23 = _mm256_packs_epi32(n[2], n[3]);
        const __m256i bytes = _mm256_permutevar8x32_epi32(
            _mm256_packs_epi16(w01, w23), _mm256_setr_epi32(0, 4, 1, 5, 2, 6, 3, 7));
        _mm256_storeu_si256(reinterpret_cast<__m256i *>(q + size_t(b) * q_step), bytes);
        const __m256i s =
            _mm256_add_epi32(_mm256_add_epi32(n[0], n[1]), _mm256_add_epi32(n[2], n[3]));
        __m128i t = _mm_add_epi32(_mm256_castsi256_si128(s), _mm256_extracti128_si256(s, 1));
        t = _mm_add_epi32(t, _mm_shuffle_epi32(t, 0x4e));
        t = _mm_add_epi32(t, _mm_shuffle_epi32(t, 0xb1));
        neg_sums[size_t(b) * step] = -_mm_cvtsi128_si32(t);
    }
}

void qgemm_tile_avx2(float *y, const ActRows &x, const void *w, WeightType type, const float *bias,
                     int M, int N, int n0, int n1) {
    if (type == WeightType::kQ8_0)
        tile(y, x, static_cast<const BlockQ8_0 *>(w), bias, M, N, n0, n1);
    else if (type == WeightType::kQ4_K)
        tile(y, x, static_cast<const BlockQ4KSub *>(w), bias, M, N, n0, n1);
    else
        tile(y, x, static_cast<const BlockQ4_0 *>(w), bias, M, N, n0, n1);
}

}  // namespace bh07::quant_detail
#else
namespace bh07::quant_detail {
void quantize_activation_row_avx2(const float *x, int K, float *d, int32_t *sums, int8_t *q,
                                  int step, int q_step) {
    quantize_activation_row(x, K, d, sums, q, step, q_step);
}
void qgemm_tile_avx2(float *y, const ActRows &x, const void *w, WeightType type, const float *bias,
                     int M, int N, int n0, int n1) {
    qgemm_tile_generic(y, x, w, type, bias, M, N, n0, n1);
}
}  // namespace bh07::quant_detail
#endif
