// AVX-512 VNNI int8 GEMM panel kernels for q8_0 and q4_0 weights repacked at load
// (PanelBlockQ8/Q4: the same panels as the 256-bit AVX-VNNI kernels). Compiled with
// -mavx512f -mavx512bw -mavx512vl -mavx512vnni (this file only); called only when the CPU has them.
//
// Why it is faster than the 256-bit form: one zmm holds a whole 16-column group of 4 k, so each
// row's 4 activation bytes feed one vpdpbusd straight from memory (an embedded broadcast, no
// shuffle), and 32 registers hold 12 rows of int32 and float accumulators. Per block of 32 k and
// 12 rows that is 96 vpdpbusd against 8 weight loads and 36 float operations.
//
// Numerics as in quant_vnni.cpp: exact int32 per block (accumulators start at -offset * block
// sum), float across blocks in k order, so results never depend on threads.
#include <cstring>

#include "core/quant.h"

#if defined(BH07_HAVE_AVX512_TU)
#include "core/avx512_intrin.h"

namespace bh07::quant_detail {

namespace {

constexpr int kRows = 12;

// The unsigned operand for k group g (k = 4g .. 4g + 3 of the block), all 16 columns.
inline __m512i weights(const PanelBlockQ8 &pb, int g) {
    return _mm512_loadu_si512(pb.q[g]);
}
inline __m512i weights(const PanelBlockQ4 &pb, int g) {
    const __m512i r = _mm512_loadu_si512(pb.qs[g & 3]);
    return _mm512_and_si512(g < 4 ? r : _mm512_srli_epi16(r, 4), _mm512_set1_epi8(0x0f));
}

// MR rows starting at row m, the 16 columns of one panel.
template <int MR, typename Block>
void rows(float *y, const ActRows &x, int m, const Block *panel, const float *bias, int N, int n0,
          int ncols) {
    const int nb = x.K / kQBlock;
    __m512 f[MR];
#pragma GCC unroll 12
    for (int r = 0; r < MR; ++r) f[r] = _mm512_setzero_ps();
    for (int b = 0; b < nb; ++b) {
        const Block &pb = panel[b];
        __m512i acc[MR];
        for (int r = 0; r < MR; ++r)
            acc[r] =
                _mm512_slli_epi32(_mm512_set1_epi32(x.neg_sums(m + r)[b]), Block::kOffsetShift);
#pragma GCC unroll 8
        for (int g = 0; g < 8; ++g) {
            const __m512i w = weights(pb, g);
#pragma GCC unroll 12
            for (int r = 0; r < MR; ++r) {
                int32_t four;
                std::memcpy(&four, x.q(m + r) + b * kQBlock + 4 * g, 4);
                acc[r] = _mm512_dpbusd_epi32(acc[r], w, _mm512_set1_epi32(four));
            }
        }
        const __m512 dw = _mm512_loadu_ps(pb.d);
#pragma GCC unroll 12
        for (int r = 0; r < MR; ++r)
            f[r] = _mm512_fmadd_ps(_mm512_cvtepi32_ps(acc[r]),
                                   _mm512_mul_ps(dw, _mm512_set1_ps(x.d(m + r)[b])), f[r]);
    }
    const __mmask16 keep = __mmask16((1u << ncols) - 1);
    const __m512 bv = bias ? _mm512_maskz_loadu_ps(keep, bias + n0) : _mm512_setzero_ps();
#pragma GCC unroll 12
    for (int r = 0; r < MR; ++r)
        _mm512_mask_storeu_ps(y + size_t(m + r) * N + n0, keep, _mm512_add_ps(f[r], bv));
}

// The last M % 12 rows, as one block of that many.
template <int MR, typename Block>
void tail(int left, float *y, const ActRows &x, int m, const Block *panel, const float *bias, int N,
          int n0, int ncols) {
    if (left == MR) return rows<MR>(y, x, m, panel, bias, N, n0, ncols);
    if constexpr (MR > 1) tail<MR - 1>(left, y, x, m, panel, bias, N, n0, ncols);
}

template <typename Block>
void panel(float *y, const ActRows &x, const Block *w, const float *bias, int M, int N, int p) {
    const int nb = x.K / kQBlock, n0 = p * 16, ncols = N - n0 < 16 ? N - n0 : 16;
    const Block *blocks = w + size_t(p) * nb;
    int m = 0;
    for (; m + kRows <= M; m += kRows) rows<kRows>(y, x, m, blocks, bias, N, n0, ncols);
    if (m < M) tail<kRows - 1>(M - m, y, x, m, blocks, bias, N, n0, ncols);
}

}  // namespace

void qgemm_panel_avx512vnni(float *y, const ActRows &x, const PanelBlockQ8 *w, const float *bias,
                            int M, int N, int p) {
    panel(y, x, w, bias, M, N, p);
}
void qgemm_panel_avx512vnni(float *y, const ActRows &x, const PanelBlockQ4 *w, const float *bias,
                            int M, int N, int p) {
    panel(y, x, w, bias, M, N, p);
}

}  // namespace bh07::quant_detail
#endif  // BH07_HAVE_AVX512_TU (kernels_absent.cpp stands in without it)
