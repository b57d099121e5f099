// bf16 weights with AVX-512 BF16 (vdpbf16ps). Compiled with -mavx512f -mavx512bw -mavx512vl
// -mavx512bf16 (this file only); called only when the CPU has them (use_avx512_bf16).
//
// Shapes: weights packed at load into panels of 16 output columns, k-pair-major
//   panel[p][k / 2][j][k % 2] = w[16 p + j][k]   (zero past N, and for k = K when K is odd)
// activations converted per row to bf16, round to nearest even, as K2 = ceil(K / 2) pairs.
// One zmm holds a k pair of all 16 columns, so one vdpbf16ps per row adds 2 k, the row's pair
// broadcast straight from memory. Register block: 12 rows x 16 columns.
//
// Numerics: each output is one chain of vdpbf16ps in k order (the instruction adds both products
// to the accumulator with round-to-nearest-even; denormal inputs count as zero), so its value does
// not depend on threads or on how rows are grouped. Against f32 activations the products carry
// the bf16 rounding of x (relative 2^-9): the price of twice the multiply-adds per instruction.
#include <cstring>

#include "core/gemm.h"

#if defined(BH07_HAVE_AVX512_TU)
#include "core/avx512_intrin.h"

namespace bh07::gemm_detail {

namespace {

constexpr int kPanel = 16, kRows = 12;

template <int MR>
void rows(float *y, const uint16_t *x, int K2, const uint16_t *panel, const float *bias, int N,
          int n0, int ncols) {
    __m512 f[MR];
#pragma GCC unroll 12
    for (int r = 0; r < MR; ++r) f[r] = _mm512_setzero_ps();
    for (int k2 = 0; k2 < K2; ++k2) {
        const __m512bh w = (__m512bh)_mm512_loadu_si512(panel + size_t(k2) * 2 * kPanel);
#pragma GCC unroll 12
        for (int r = 0; r < MR; ++r) {
            int32_t pair;
            std::memcpy(&pair, x + (size_t(r) * K2 + k2) * 2, 4);
            f[r] = _mm512_dpbf16_ps(f[r], (__m512bh)_mm512_set1_epi32(pair), w);
        }
    }
    const __mmask16 keep = __mmask16((1u << ncols) - 1);
    const __m512 bv = bias ? _mm512_maskz_loadu_ps(keep, bias + n0) : _mm512_setzero_ps();
#pragma GCC unroll 12
    for (int r = 0; r < MR; ++r)
        _mm512_mask_storeu_ps(y + size_t(r) * N + n0, keep, _mm512_add_ps(f[r], bv));
}

// The last M % 12 rows, as one block of that many.
template <int MR>
void tail(int left, float *y, const uint16_t *x, int K2, const uint16_t *panel, const float *bias,
          int N, int n0, int ncols) {
    if (left == MR) return rows<MR>(y, x, K2, panel, bias, N, n0, ncols);
    if constexpr (MR > 1) tail<MR - 1>(left, y, x, K2, panel, bias, N, n0, ncols);
}

}  // namespace

void convert_row_bf16(const float *x, int K, uint16_t *out) {
    int k = 0;
    for (; k + 16 <= K; k += 16)
        _mm256_storeu_si256(reinterpret_cast<__m256i *>(out + k),
                            (__m256i)_mm512_cvtneps_pbh(_mm512_loadu_ps(x + k)));
    const __mmask16 rest = __mmask16((1u << (K - k)) - 1);
    const __m256i last = (__m256i)_mm512_cvtneps_pbh(_mm512_maskz_loadu_ps(rest, x + k));
    // The odd k's partner, if any, is the zero just converted.
    const int pad = (K + 1) / 2 * 2 - k;
    _mm256_mask_storeu_epi16(out + k, __mmask16((1u << pad) - 1), last);
}

void panel_avx512bf16(float *y, const uint16_t *x, const uint16_t *packed, const float *bias, int M,
                      int N, int K, int p) {
    const int K2 = (K + 1) / 2, n0 = p * kPanel, ncols = N - n0 < kPanel ? N - n0 : kPanel;
    const uint16_t *panel = packed + size_t(p) * K2 * 2 * kPanel;
    int m = 0;
    for (; m + kRows <= M; m += kRows)
        rows<kRows>(y + size_t(m) * N, x + size_t(m) * K2 * 2, K2, panel, bias, N, n0, ncols);
    if (m < M)
        tail<kRows - 1>(M - m, y + size_t(m) * N, x + size_t(m) * K2 * 2, K2, panel, bias, N, n0,
                        ncols);
}

}  // namespace bh07::gemm_detail
#endif  // BH07_HAVE_AVX512_TU (kernels_absent.cpp stands in without it)
