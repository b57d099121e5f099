// AVX2 + FMA f32 panel kernel (compiled with -mavx2 -mfma -mf16c; called only when the CPU has
// them), reading f32 panels, or f16/bf16 panels widened to f32 as they are loaded.
// The same algorithm as gemm_tile.inc, written with intrinsics because compilers do not keep the
// 6 x 16 accumulator block in the 16 ymm registers on their own: 12 accumulators, 2 weight
// vectors, 1 broadcast. Each output is one FMA chain in k order.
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

// Six rows: the accumulators are named values (an array of them ends up on the stack).
template <class Panel>
void block6(float *y, const float *x, Panel panel, const float *bias, int N, int K, int n0,
            int ncols) {
    __m256 c00 = _mm256_setzero_ps(), c01 = c00, c10 = c00, c11 = c00, c20 = c00, c21 = c00;
    __m256 c30 = c00, c31 = c00, c40 = c00, c41 = c00, c50 = c00, c51 = c00;
    const size_t ks = size_t(K);
    const float *x0 = x, *x1 = x + ks, *x2 = x + 2 * ks, *x3 = x + 3 * ks, *x4 = x + 4 * ks,
                *x5 = x + 5 * ks;
    for (int k = 0; k < K; ++k) {
        __m256 b0, b1;
        panel.at(k, b0, b1);
        __m256 a = _mm256_broadcast_ss(x0 + k);
        c00 = _mm256_fmadd_ps(a, b0, c00);
        c01 = _mm256_fmadd_ps(a, b1, c01);
        a = _mm256_broadcast_ss(x1 + k);
        c10 = _mm256_fmadd_ps(a, b0, c10);
        c11 = _mm256_fmadd_ps(a, b1, c11);
        a = _mm256_broadcast_ss(x2 + k);
        c20 = _mm256_fmadd_ps(a, b0, c20);
        c21 = _mm256_fmadd_ps(a, b1, c21);
        a = _mm256_broadcast_ss(x3 + k);
        c30 = _mm256_fmadd_ps(a, b0, c30);
        c31 = _mm256_fmadd_ps(a, b1, c31);
        a = _mm256_broadcast_ss(x4 + k);
        c40 = _mm256_fmadd_ps(a, b0, c40);
        c41 = _mm256_fmadd_ps(a, b1, c41);
        a = _mm256_broadcast_ss(x5 + k);
        c50 = _mm256_fmadd_ps(a, b0, c50);
        c51 = _mm256_fmadd_ps(a, b1, c51);
    }
    store_row(y, c00, c01, bias, n0, ncols);
    store_row(y + size_t(N), c10, c11, bias, n0, ncols);
    store_row(y + 2 * size_t(N), c20, c21, bias, n0, ncols);
    store_row(y + 3 * size_t(N), c30, c31, bias, n0, ncols);
    store_row(y + 4 * size_t(N), c40, c41, bias, n0, ncols);
    store_row(y + 5 * size_t(N), c50, c51, bias, n0, ncols);
}

template <class Panel>
void block1(float *y, const float *x, Panel panel, const float *bias, int K, int n0, int ncols) {
    __m256 c0 = _mm256_setzero_ps(), c1 = c0;
    for (int k = 0; k < K; ++k) {
        __m256 b0, b1;
        panel.at(k, b0, b1);
        const __m256 a = _mm256_broadcast_ss(x + k);
        c0 = _mm256_fmadd_ps(a, b0, c0);
        c1 = _mm256_fmadd_ps(a, b1, c1);
    }
    store_row(y, c0, c1, bias, n0, ncols);
}

template <class Panel>
void rows(float *y, const float *x, Panel panel, const float *bias, int M, int N, int K, int n0) {
    const int ncols = N - n0 < kPanel ? N - n0 : kPanel;
    int m = 0;
    for (; m + kMr <= M; m += kMr)
        block6(y + size_t(m) * N, x + size_t(m) * K, panel, bias, N, K, n0, ncols);
    for (; m < M; ++m) block1(y + size_t(m) * N, x + size_t(m) * K, panel, bias, K, n0, ncols);
}

}  // namespace

void panel_avx2(float *y, const float *x, const float *packed, const float *bias, int M, int N,
                int K, int p) {
    rows(y, x, F32Panel{packed + size_t(p) * K * kPanel}, bias, M, N, K, p * kPanel);
}

void panel_half_avx2(float *y, const float *x, const uint16_t *packed, bool bf16, const float *bias,
                     int M, int N, int K, int p) {
    const uint16_t *w = packed + size_t(p) * K * kPanel;
    if (bf16)
        rows(y, x, BF16Panel{w}, bias, M, N, K, p * kPanel);
    else
        rows(y, x, F16Panel{w}, bias, M, N, K, p * kPanel);
}

}  // namespace bh07::gemm_detail
#endif  // BH07_HAVE_AVX2_TU (kernels_absent.cpp stands in without it)
