// The lane kernels of masked attention on bf16 operands (AVX-512 BF16: vdpbf16ps). Compiled with
// the AVX-512 flags and -mavx512bf16 (this file only); called only if use_avx512_bf16().
//
// Shapes (one kv head, 16 lanes = up to 16 of its queries):
//   qt2 [head_dim / 2][16][2]   lane l's query dims 2i and 2i + 1 at qt2[32 i + 2 l + 0 / 1]
//   k   [slots][head_dim]        key rows, as in the f32 cache
//   v2  [slots / 2][head_dim][2] value rows in slot pairs: dim d of slots 2i, 2i + 1 side by side
//   p2  [pairs][16][2]           lane l's probabilities of slots 2i, 2i + 1
// One vdpbf16ps adds two products per lane (a dim pair of a score, a slot pair of a weighted sum)
// to an f32 accumulator, so each lane's result is one chain, in dim-pair order for a score and in
// slot-pair order for a weighted sum: as in the f32 lane kernels it depends on neither the other
// lanes nor the slots outside the lane's set. The operands carry bf16's rounding (relative 2^-9);
// the sums are f32. Products of bf16 are exact in f32; the instruction treats denormal inputs as 0.
#include <cstring>

#include "core/attention.h"

#if defined(BH07_HAVE_AVX512_TU)
#include "core/avx512_intrin.h"

namespace bh07::attention_detail {

namespace {
inline __m512bh bcast_pair(const uint16_t *p) {
    int32_t pair;
    std::memcpy(&pair, p, 4);
    return (__m512bh)_mm512_set1_epi32(pair);
}

template <int D>
void lane_scores_block_bf16(float *s, const uint16_t *qt2, const uint16_t *k, float scale,
                            const char *ahead) {
    __m512 a[16];
#pragma GCC unroll 16
    for (int t = 0; t < 16; ++t) a[t] = _mm512_setzero_ps();
    for (int i = 0; i < D / 2; ++i) {
        if (ahead) _mm_prefetch(ahead + 64 * i, _MM_HINT_T0);  // 16 rows of D halves: D / 2 lines
        const __m512bh q = (__m512bh)_mm512_loadu_si512(qt2 + 32 * i);
#pragma GCC unroll 16
        for (int t = 0; t < 16; ++t)
            a[t] = _mm512_dpbf16_ps(a[t], q, bcast_pair(k + t * D + 2 * i));
    }
    const __m512 sc = _mm512_set1_ps(scale);
#pragma GCC unroll 16
    for (int t = 0; t < 16; ++t) _mm512_storeu_ps(s + 16 * t, _mm512_mul_ps(a[t], sc));
}
}  // namespace

void lane_scores_bf16(float *s, const uint16_t *qt2, const uint16_t *k, int head_dim, float scale,
                      const uint16_t *ahead) {
    const char *pf = reinterpret_cast<const char *>(ahead);
    if (with_lane_dim(head_dim, [&](auto D) {
            lane_scores_block_bf16<decltype(D)::value>(s, qt2, k, scale, pf);
        }))
        return;
    // Any other even head_dim (the dispatch does not send one), the same chains.
    for (int t = 0; t < 16; ++t) {
        __m512 a = _mm512_setzero_ps();
        for (int i = 0; i < head_dim / 2; ++i)
            a = _mm512_dpbf16_ps(a, (__m512bh)_mm512_loadu_si512(qt2 + 32 * i),
                                 bcast_pair(k + size_t(t) * head_dim + 2 * i));
        _mm512_storeu_ps(s + 16 * t, _mm512_mul_ps(a, _mm512_set1_ps(scale)));
    }
}

void lane_queries_bf16(uint16_t *qt2, const float *qt, int head_dim) {
    // Lanes 0-7 of dims 2i and 2i + 1 interleaved, then lanes 8-15.
    const __m512i lo = _mm512_setr_epi32(0, 16, 1, 17, 2, 18, 3, 19, 4, 20, 5, 21, 6, 22, 7, 23);
    const __m512i hi = _mm512_add_epi32(lo, _mm512_set1_epi32(8));
    for (int i = 0; i < head_dim / 2; ++i) {
        const __m512 d0 = _mm512_loadu_ps(qt + 32 * i), d1 = _mm512_loadu_ps(qt + 32 * i + 16);
        const __m512bh v = _mm512_cvtne2ps_pbh(_mm512_permutex2var_ps(d0, hi, d1),
                                               _mm512_permutex2var_ps(d0, lo, d1));
        _mm512_storeu_si512(qt2 + 32 * i, (__m512i)v);
    }
}

void lane_pairs_bf16(uint16_t *p2, const float *s, const uint16_t *lanes, int n_pairs) {
    const __m512i lo = _mm512_setr_epi32(0, 16, 1, 17, 2, 18, 3, 19, 4, 20, 5, 21, 6, 22, 7, 23);
    const __m512i hi = _mm512_add_epi32(lo, _mm512_set1_epi32(8));
    // In place is safe: pair i is written at bytes [64 i, 64 i + 64), read from [128 i, 128 i +
    // 128).
    for (int i = 0; i < n_pairs; ++i) {
        const __m512 a = _mm512_maskz_loadu_ps(lanes[2 * i], s + 32 * i);
        const __m512 b = _mm512_maskz_loadu_ps(lanes[2 * i + 1], s + 32 * i + 16);
        const __m512bh v =
            _mm512_cvtne2ps_pbh(_mm512_permutex2var_ps(a, hi, b), _mm512_permutex2var_ps(a, lo, b));
        _mm512_storeu_si512(p2 + 32 * i, (__m512i)v);
    }
}

void lane_weighted_sum_bf16(float *out_t, const uint16_t *p2, const uint16_t *v2,
                            const uint16_t *lanes, int n_pairs, int head_dim, const uint16_t *ahead,
                            int ahead_pairs) {
    // The pairs' lines, one per (dim pass, pair); ahead's, ahead_pairs pairs, spread over them.
    const char *pf = reinterpret_cast<const char *>(ahead);
    const int pf_lines = ahead ? ahead_pairs * head_dim / 16 : 0;
    int line = 0;
    for (int d0 = 0; d0 < head_dim; d0 += 16) {
        __m512 a[16];
#pragma GCC unroll 16
        for (int t = 0; t < 16; ++t) a[t] = _mm512_loadu_ps(out_t + 16 * (d0 + t));
        for (int i = 0; i < n_pairs; ++i) {
            if (line < pf_lines) _mm_prefetch(pf + 64 * size_t(line++), _MM_HINT_T0);
            const bool first = lanes[2 * i] != 0, second = lanes[2 * i + 1] != 0;
            if (!first && !second) continue;
            const __m512bh pi = (__m512bh)_mm512_loadu_si512(p2 + 32 * i);
            const uint16_t *vr = v2 + (size_t(i) * head_dim + d0) * 2;
            if (first && second) {
#pragma GCC unroll 16
                for (int t = 0; t < 16; ++t)
                    a[t] = _mm512_dpbf16_ps(a[t], pi, bcast_pair(vr + 2 * t));
            } else {
                // A slot outside every lane's set adds nothing, whatever its row holds (the
                // slot may never have been written): its half of each value pair is zeroed.
                const __m512i keep = _mm512_set1_epi32(first ? 0x0000ffff : int32_t(0xffff0000u));
#pragma GCC unroll 16
                for (int t = 0; t < 16; ++t)
                    a[t] = _mm512_dpbf16_ps(
                        a[t], pi,
                        (__m512bh)_mm512_and_si512((__m512i)bcast_pair(vr + 2 * t), keep));
            }
        }
#pragma GCC unroll 16
        for (int t = 0; t < 16; ++t) _mm512_storeu_ps(out_t + 16 * (d0 + t), a[t]);
    }
}

}  // namespace bh07::attention_detail
#endif  // BH07_HAVE_AVX512_TU (kernels_absent.cpp stands in without it)
