// AVX-VNNI (256-bit) int8 GEMM panel kernels for q8_0 and q4_0 weights repacked at load
// (PanelBlockQ8/Q4). Compiled with -mavx2 -mfma -mf16c -mavxvnni (this file only); called only
// when the CPU has AVX-VNNI and not AVX-512 VNNI (quant_avx512.cpp is the wider form).
//
// Register block: 3 activation rows x 16 columns (two ymm halves). Per group of 4 k: the panel's
// 64 bytes of unsigned weights, and per row one 4-byte broadcast of its signed activations into
// two vpdpbusd. Each block of 32 k starts its int32 accumulators at -offset * (the row's block
// sum), so they end exact; they are converted once and added with the 16 column scales times the
// row's scale (q4_k's start at 0 and add their min term after). Exact int32 inside a block, float
// across blocks in k order: results never depend on threads.
#include <cstring>

#include "core/quant.h"

#if defined(BH07_HAVE_VNNI_TU)
#include <immintrin.h>

namespace bh07::quant_detail {

namespace {

constexpr int kRows = 3;

// The unsigned operand for k group g (k = 4g .. 4g + 3 of the block), columns 0-7 and 8-15.
inline void weights(const PanelBlockQ8 &pb, int g, __m256i &w0, __m256i &w1) {
    w0 = _mm256_loadu_si256(reinterpret_cast<const __m256i *>(pb.q[g][0]));
    w1 = _mm256_loadu_si256(reinterpret_cast<const __m256i *>(pb.q[g][8]));
}
inline void weights(const PanelBlockQ4 &pb, int g, __m256i &w0, __m256i &w1) {
    const __m256i low4 = _mm256_set1_epi8(0x0f);
    const __m256i r0 = _mm256_loadu_si256(reinterpret_cast<const __m256i *>(pb.qs[g & 3][0]));
    const __m256i r1 = _mm256_loadu_si256(reinterpret_cast<const __m256i *>(pb.qs[g & 3][8]));
    w0 = _mm256_and_si256(g < 4 ? r0 : _mm256_srli_epi16(r0, 4), low4);
    w1 = _mm256_and_si256(g < 4 ? r1 : _mm256_srli_epi16(r1, 4), low4);
}
inline void weights(const PanelBlockQ4K &pb, int g, __m256i &w0, __m256i &w1) {
    weights(pb.q, g, w0, w1);
}

// MR rows starting at row m, the 16 columns of one panel.
template <int MR, typename Block>
void rows(float *y, const ActRows &x, int m, const Block *panel, const float *bias, int N, int n0,
          int ncols) {
    const int nb = x.K / kQBlock;
    __m256 f[MR][2];
    for (int r = 0; r < MR; ++r) f[r][0] = f[r][1] = _mm256_setzero_ps();
    for (int b = 0; b < nb; ++b) {
        const Block &pb = panel[b];
        __m256i acc[MR][2];
        for (int r = 0; r < MR; ++r) {
            acc[r][0] = acc[r][1] = _mm256_setzero_si256();
            if constexpr (!kPanelHasMins<Block>)
                acc[r][0] = acc[r][1] =
                    _mm256_slli_epi32(_mm256_set1_epi32(x.neg_sums(m + r)[b]), Block::kOffsetShift);
        }
        for (int g = 0; g < 8; ++g) {
            __m256i w0, w1;
            weights(pb, g, w0, w1);
            for (int r = 0; r < MR; ++r) {
                int32_t four;
                std::memcpy(&four, x.q(m + r) + b * kQBlock + 4 * g, 4);
                const __m256i a = _mm256_set1_epi32(four);
                acc[r][0] = _mm256_dpbusd_avx_epi32(acc[r][0], w0, a);
                acc[r][1] = _mm256_dpbusd_avx_epi32(acc[r][1], w1, a);
            }
        }
        const float *d = panel_scales(pb);
        const __m256 dw0 = _mm256_loadu_ps(d), dw1 = _mm256_loadu_ps(d + 8);
        for (int r = 0; r < MR; ++r) {
            const __m256 s = _mm256_set1_ps(x.d(m + r)[b]);
            f[r][0] =
                _mm256_fmadd_ps(_mm256_cvtepi32_ps(acc[r][0]), _mm256_mul_ps(dw0, s), f[r][0]);
            f[r][1] =
                _mm256_fmadd_ps(_mm256_cvtepi32_ps(acc[r][1]), _mm256_mul_ps(dw1, s), f[r][1]);
            if constexpr (kPanelHasMins<Block>) {  // - m * sum(x): m * d_x * neg_sum
                const __m256 ns = _mm256_set1_ps(float(x.neg_sums(m + r)[b]));
                f[r][0] = _mm256_fmadd_ps(ns, _mm256_mul_ps(_mm256_loadu_ps(pb.m), s), f[r][0]);
                f[r][1] = _mm256_fmadd_ps(ns, _mm256_mul_ps(_mm256_loadu_ps(pb.m + 8), s), f[r][1]);
            }
        }
    }
    for (int r = 0; r < MR; ++r) {
        alignas(32) float out[16];
        _mm256_store_ps(out, f[r][0]);
        _mm256_store_ps(out + 8, f[r][1]);
        float *yr = y + size_t(m + r) * N + n0;
        for (int j = 0; j < ncols; ++j) yr[j] = out[j] + (bias ? bias[n0 + j] : 0.0f);
    }
}

template <typename Block>
void panel(float *y, const ActRows &x, const Block *w, const float *bias, int M, int N, int p) {
    const int nb = x.K / kQBlock, n0 = p * 16, ncols = N - n0 < 16 ? N - n0 : 16;
    const Block *blocks = w + size_t(p) * nb;
    int m = 0;
    for (; m + kRows <= M; m += kRows) rows<kRows>(y, x, m, blocks, bias, N, n0, ncols);
    if (M - m == 2) rows<2>(y, x, m, blocks, bias, N, n0, ncols);
    if (M - m == 1) rows<1>(y, x, m, blocks, bias, N, n0, ncols);
}

}  // namespace

void qgemm_panel_avxvnni(float *y, const ActRows &x, const PanelBlockQ8 *w, const float *bias,
                         int M, int N, int p) {
    panel(y, x, w, bias, M, N, p);
}
void qgemm_panel_avxvnni(float *y, const ActRows &x, const PanelBlockQ4 *w, const float *bias,
                         int M, int N, int p) {
    panel(y, x, w, bias, M, N, p);
}
void qgemm_panel_avxvnni(float *y, const ActRows &x, const PanelBlockQ4K *w, const float *bias,
                         int M, int N, int p) {
    panel(y, x, w, bias, M, N, p);
}

}  // namespace bh07::quant_detail
#endif  // BH07_HAVE_VNNI_TU (kernels_absent.cpp stands in without it)
