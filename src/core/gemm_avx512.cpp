// AVX-512 f32 panel kernel (compiled with the AVX-512 flags; called only when use_avx512()),
// reading f32 panels, or f16/bf16 panels widened to f32 as they are loaded.
// The algorithm of gemm_tile.inc with one zmm per panel row: a block of 12 rows x 16 columns is
// 12 accumulators, one weight vector and a broadcast per row, so a k step is 12 FMAs for one
// weight load, and two 512-bit FMA units run twice the AVX2 kernel's multiply-adds per cycle.
// Each output is the same FMA chain in k order as in the AVX2 kernel: the two give the same bits
// (the kernel tests compare them).
#include <cstddef>

#include "core/gemm.h"

#if defined(BH07_HAVE_AVX512_TU)
#include "core/avx512_intrin.h"

namespace bh07::gemm_detail {

namespace {

constexpr int kPanel = 16, kMr = 12;

struct F32Panel {
    const float *w;
    __m512 at(int k) const { return _mm512_loadu_ps(w + size_t(k) * kPanel); }
};
struct F16Panel {
    const uint16_t *w;
    __m512 at(int k) const {
        return _mm512_cvtph_ps(
            _mm256_loadu_si256(reinterpret_cast<const __m256i *>(w + size_t(k) * kPanel)));
    }
};
struct BF16Panel {
    const uint16_t *w;
    __m512 at(int k) const {  // bf16 is the top half of an f32: widening is a shift
        const __m256i h =
            _mm256_loadu_si256(reinterpret_cast<const __m256i *>(w + size_t(k) * kPanel));
        return _mm512_castsi512_ps(_mm512_slli_epi32(_mm512_cvtepu16_epi32(h), 16));
    }
};

// Columns n0 .. n0 + ncols of one output row: acc + bias, as the AVX2 kernel adds them.
void store_row(float *yr, __m512 acc, const float *bias, int n0, int ncols) {
    const __mmask16 m = __mmask16((1u << ncols) - 1u);
    if (bias) acc = _mm512_add_ps(acc, _mm512_maskz_loadu_ps(m, bias + n0));
    _mm512_mask_storeu_ps(yr + n0, m, acc);
}

template <int MR, class Panel>
void block(float *y, const float *x, Panel panel, const float *bias, int N, int K, int n0,
           int ncols) {
    __m512 acc[MR];
#pragma GCC unroll 12
    for (int r = 0; r < MR; ++r) acc[r] = _mm512_setzero_ps();
    for (int k = 0; k < K; ++k) {
        const __m512 b = panel.at(k);
#pragma GCC unroll 12
        for (int r = 0; r < MR; ++r)
            acc[r] = _mm512_fmadd_ps(_mm512_set1_ps(x[size_t(r) * K + k]), b, acc[r]);
    }
#pragma GCC unroll 12
    for (int r = 0; r < MR; ++r) store_row(y + size_t(r) * N, acc[r], bias, n0, ncols);
}

#include "core/gemm_rows.inc"

}  // namespace

void panel_avx512(float *y, const float *x, const float *packed, const float *bias, int M, int N,
                  int K, int p) {
    rows(y, x, F32Panel{packed + size_t(p) * K * kPanel}, bias, M, N, K, p * kPanel);
}

void panel_half_avx512(float *y, const float *x, const uint16_t *packed, bool bf16,
                       const float *bias, int M, int N, int K, int p) {
    const uint16_t *w = packed + size_t(p) * K * kPanel;
    if (bf16)
        rows(y, x, BF16Panel{w}, bias, M, N, K, p * kPanel);
    else
        rows(y, x, F16Panel{w}, bias, M, N, K, p * kPanel);
}

}  // namespace bh07::gemm_detail
#endif  // BH07_HAVE_AVX512_TU (kernels_absent.cpp stands in without it)
