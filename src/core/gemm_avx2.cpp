// AVX2 + FMA f32 panel kernel (compiled with -mavx2 -mfma -mf16c; called only when the CPU has
// them), reading f32 panels, or f16/bf16 panels widened to f32 as they are loaded.
// The same algorithm as gemm_tile.inc, written with intrinsics so the 6 x 16 accumulator block
// stays in the 16 ymm registers. The last M % 6 rows take one smaller block (not single rows).
// Each output is one FMA chain in k order.
#include <cstddef>

#include "core/gemm.h"

#if defined(BH07_HAVE_AVX2_TU)
#include <immintrin.h>

namespace bh07::gemm_detail {

namespace {

constexpr int kPanel = 16, kMr = 6;

// Row k of a panel (16 weights) as two f32 vectors, from f32, f16 or bf16 panels: the widening is
// exact, so the three give the same products for the same values.
struct F32Panel {
    const float *w;
    void at(int k, __m256 &lo, __m256 &hi) const {
        lo = _mm256_loadu_ps(w + size_t(k) * kPanel);
        hi = _mm256_loadu_ps(w + size_t(k) * kPanel + 8);
    }
};
struct F16Panel {
    const uint16_t *w;
    void at(int k, __m256 &lo, __m256 &hi) const {
        const __m128i *p = reinterpret_cast<const __m128i *>(w + size_t(k) * kPanel);
        lo = _mm256_cvtph_ps(_mm_loadu_si128(p));
        hi = _mm256_cvtph_ps(_mm_loadu_si128(p + 1));
    }
};
struct BF16Panel {
    const uint16_t *w;
    static __m256 widen(__m128i h) {
        return _mm256_castsi256_ps(_mm256_slli_epi32(_mm256_cvtepu16_epi32(h), 16));
    }
    void at(int k, __m256 &lo, __m256 &hi) const {
        const __m128i *p = reinterpret_cast<const __m128i *>(w + size_t(k) * kPanel);
        lo = widen(_mm_loadu_si128(p));
        hi = widen(_mm_loadu_si128(p + 1));
    }
};

// yr: the output row; columns n0 .. n0 + ncols are written.
void store_row(float *yr, __m256 lo, __m256 hi, const float *bias, int n0, int ncols) {
    alignas(32) float out[kPanel];
    _mm256_store_ps(out, lo);
    _mm256_store_ps(out + 8, hi);
    for (int j = 0; j < ncols; ++j) yr[n0 + j] = out[j] + (bias ? bias[n0 + j] : 0.0f);
}

// MR rows (1..6) x 16 columns: 2 MR accumulators, 2 weight vectors, 1 broadcast. The loops are
// unrolled so the accumulators live in registers.
template <int MR, class Panel>
void block(float *y, const float *x, Panel panel, const float *bias, int N, int K, int n0,
           int ncols) {
    __m256 lo[MR], hi[MR];  // in registers as long as every loop over r is unrolled
#pragma GCC unroll 6
    for (int r = 0; r < MR; ++r) lo[r] = hi[r] = _mm256_setzero_ps();
    for (int k = 0; k < K; ++k) {
        __m256 b0, b1;
        panel.at(k, b0, b1);
#pragma GCC unroll 6
        for (int r = 0; r < MR; ++r) {
            const __m256 a = _mm256_broadcast_ss(x + size_t(r) * K + k);
            lo[r] = _mm256_fmadd_ps(a, b0, lo[r]);
            hi[r] = _mm256_fmadd_ps(a, b1, hi[r]);
        }
    }
#pragma GCC unroll 6
    for (int r = 0; r < MR; ++r) store_row(y + size_t(r) * N, lo[r], hi[r], bias, n0, ncols);
}

#include "core/gemm_rows.inc"

}  // namespace

void panel_avx2(float *y, const float *x, const float *packed, const float *bias, int M, int N,
                int K, int p, int np) {
    f32_panels(y, x, packed, bias, M, N, K, p, np);
}

void panel_half_avx2(float *y, const float *x, const uint16_t *packed, bool bf16, const float *bias,
                     int M, int N, int K, int p, int np) {
    half_panels(y, x, packed, bf16, bias, M, N, K, p, np);
}

}  // namespace bh07::gemm_detail
#endif  // BH07_HAVE_AVX2_TU (kernels_absent.cpp stands in without it)
