// AVX-VNNI int8 GEMM panel kernels for q8_0 and q4_0 weights repacked at load (PanelBlockQ8/Q4).
// Compiled with -mavx2 -mfma -mf16c -mavxvnni (this file only); called only when the CPU has
// AVX-VNNI.
//
// Register block: 3 activation rows x 16 columns. Per group of 4 k: one 4-byte broadcast of each
// row's activations (as unsigned x + 128) and two vpdpbusd per row into int32 accumulators; per
// block of 32 k the accumulators, less the +128 correction, are converted once and added with
// the 16 column scales times the row's scale. Exact int32 inside a block, float across blocks in
// k order, so results never depend on threads.
#include <cstring>

#include "core/quant.h"

#if defined(BH07_HAVE_VNNI_TU)
#include <immintrin.h>

namespace bh07::quant_detail {

namespace {

// f += float(i) * (dw * dx) for the two 8-column halves of one row.
inline void add_scaled(__m256 &f0, __m256 &f1, __m256i i0, __m256i i1, __m256 dw0, __m256 dw1,
                       float dx) {
    const __m256 s = _mm256_set1_ps(dx);
    f0 = _mm256_fmadd_ps(_mm256_cvtepi32_ps(i0), _mm256_mul_ps(dw0, s), f0);
    f1 = _mm256_fmadd_ps(_mm256_cvtepi32_ps(i1), _mm256_mul_ps(dw1, s), f1);
}

// Writes MR rows of 16 accumulated columns (ncols of them real) plus bias.
template <int MR>
void store_rows(float *y, int m, int N, int n0, int ncols, const float *bias,
                const __m256 (&acc)[3][2]) {
    for (int r = 0; r < MR; ++r) {
        alignas(32) float out[16];
        _mm256_store_ps(out, acc[r][0]);
        _mm256_store_ps(out + 8, acc[r][1]);
        float *yr = y + size_t(m + r) * N + n0;
        for (int j = 0; j < ncols; ++j) yr[j] = out[j] + (bias ? bias[n0 + j] : 0.0f);
    }
}

template <int MR>
void block(float *y, const ActRows &x, int m, const PanelBlockQ8 *panel, const float *bias, int N,
           int n0, int ncols) {
    const int nb = x.K / kQBlock;
    const __m256i flip = _mm256_set1_epi8(char(0x80));  // x + 128 as unsigned = x ^ 0x80
    const int8_t *q[3] = {x.q(m), MR > 1 ? x.q(m + 1) : nullptr, MR > 2 ? x.q(m + 2) : nullptr};
    const float *d[3] = {x.d(m), MR > 1 ? x.d(m + 1) : nullptr, MR > 2 ? x.d(m + 2) : nullptr};
    __m256 f00 = _mm256_setzero_ps(), f01 = f00, f10 = f00, f11 = f00, f20 = f00, f21 = f00;
    for (int b = 0; b < nb; ++b) {
        const PanelBlockQ8 &pb = panel[b];
        const __m256i c0 = _mm256_sub_epi32(
            _mm256_setzero_si256(), _mm256_loadu_si256(reinterpret_cast<const __m256i *>(pb.corr)));
        const __m256i c1 =
            _mm256_sub_epi32(_mm256_setzero_si256(),
                             _mm256_loadu_si256(reinterpret_cast<const __m256i *>(pb.corr + 8)));
        __m256i i00 = c0, i01 = c1, i10 = c0, i11 = c1, i20 = c0, i21 = c1;
        for (int g = 0; g < 8; ++g) {
            const __m256i w0 = _mm256_loadu_si256(reinterpret_cast<const __m256i *>(pb.q[g][0]));
            const __m256i w1 = _mm256_loadu_si256(reinterpret_cast<const __m256i *>(pb.q[g][8]));
            int32_t four;
            std::memcpy(&four, q[0] + b * kQBlock + 4 * g, 4);
            __m256i a = _mm256_xor_si256(_mm256_set1_epi32(four), flip);
            i00 = _mm256_dpbusd_avx_epi32(i00, a, w0);
            i01 = _mm256_dpbusd_avx_epi32(i01, a, w1);
            if constexpr (MR > 1) {
                std::memcpy(&four, q[1] + b * kQBlock + 4 * g, 4);
                a = _mm256_xor_si256(_mm256_set1_epi32(four), flip);
                i10 = _mm256_dpbusd_avx_epi32(i10, a, w0);
                i11 = _mm256_dpbusd_avx_epi32(i11, a, w1);
            }
            if constexpr (MR > 2) {
                std::memcpy(&four, q[2] + b * kQBlock + 4 * g, 4);
                a = _mm256_xor_si256(_mm256_set1_epi32(four), flip);
                i20 = _mm256_dpbusd_avx_epi32(i20, a, w0);
                i21 = _mm256_dpbusd_avx_epi32(i21, a, w1);
            }
        }
        const __m256 dw0 = _mm256_loadu_ps(pb.d), dw1 = _mm256_loadu_ps(pb.d + 8);
        add_scaled(f00, f01, i00, i01, dw0, dw1, d[0][b]);
        if constexpr (MR > 1) add_scaled(f10, f11, i10, i11, dw0, dw1, d[1][b]);
        if constexpr (MR > 2) add_scaled(f20, f21, i20, i21, dw0, dw1, d[2][b]);
    }
    const __m256 acc[3][2] = {{f00, f01}, {f10, f11}, {f20, f21}};
    store_rows<MR>(y, m, N, n0, ncols, bias, acc);
}

// q4_0: the nibbles are the unsigned operand of vpdpbusd as they are; the -8 offset is taken out
// by starting each block's accumulators at -8 * (sum of the row's quantised activations).
template <int MR>
void block_q4(float *y, const ActRows &x, int m, const PanelBlockQ4 *panel, const float *bias,
              int N, int n0, int ncols) {
    const int nb = x.K / kQBlock;
    const __m256i low4 = _mm256_set1_epi8(0x0f);
    const int8_t *q[3] = {x.q(m), MR > 1 ? x.q(m + 1) : nullptr, MR > 2 ? x.q(m + 2) : nullptr};
    const float *d[3] = {x.d(m), MR > 1 ? x.d(m + 1) : nullptr, MR > 2 ? x.d(m + 2) : nullptr};
    const int32_t *sx[3] = {x.sums(m), MR > 1 ? x.sums(m + 1) : nullptr,
                            MR > 2 ? x.sums(m + 2) : nullptr};
    __m256 f00 = _mm256_setzero_ps(), f01 = f00, f10 = f00, f11 = f00, f20 = f00, f21 = f00;
    for (int b = 0; b < nb; ++b) {
        const PanelBlockQ4 &pb = panel[b];
        __m256i i00 = _mm256_set1_epi32(-8 * sx[0][b]), i01 = i00, i10 = i00, i11 = i00, i20 = i00,
                i21 = i00;
        if constexpr (MR > 1) i10 = i11 = _mm256_set1_epi32(-8 * sx[1][b]);
        if constexpr (MR > 2) i20 = i21 = _mm256_set1_epi32(-8 * sx[2][b]);
        const int8_t *xb[3] = {q[0] + b * kQBlock, MR > 1 ? q[1] + b * kQBlock : nullptr,
                               MR > 2 ? q[2] + b * kQBlock : nullptr};
        for (int h = 0; h < 4; ++h) {
            for (int half = 0; half < 2; ++half) {  // low nibbles: k group h; high: group h + 4
                const __m256i r0 =
                    _mm256_loadu_si256(reinterpret_cast<const __m256i *>(pb.qs[h][0]));
                const __m256i r1 =
                    _mm256_loadu_si256(reinterpret_cast<const __m256i *>(pb.qs[h][8]));
                const __m256i w0 = _mm256_and_si256(half ? _mm256_srli_epi16(r0, 4) : r0, low4);
                const __m256i w1 = _mm256_and_si256(half ? _mm256_srli_epi16(r1, 4) : r1, low4);
                const int off = 4 * (h + 4 * half);
                int32_t four;
                std::memcpy(&four, xb[0] + off, 4);
                __m256i a = _mm256_set1_epi32(four);
                i00 = _mm256_dpbusd_avx_epi32(i00, w0, a);
                i01 = _mm256_dpbusd_avx_epi32(i01, w1, a);
                if constexpr (MR > 1) {
                    std::memcpy(&four, xb[1] + off, 4);
                    a = _mm256_set1_epi32(four);
                    i10 = _mm256_dpbusd_avx_epi32(i10, w0, a);
                    i11 = _mm256_dpbusd_avx_epi32(i11, w1, a);
                }
                if constexpr (MR > 2) {
                    std::memcpy(&four, xb[2] + off, 4);
                    a = _mm256_set1_epi32(four);
                    i20 = _mm256_dpbusd_avx_epi32(i20, w0, a);
                    i21 = _mm256_dpbusd_avx_epi32(i21, w1, a);
                }
            }
        }
        const __m256 dw0 = _mm256_loadu_ps(pb.d), dw1 = _mm256_loadu_ps(pb.d + 8);
        add_scaled(f00, f01, i00, i01, dw0, dw1, d[0][b]);
        if constexpr (MR > 1) add_scaled(f10, f11, i10, i11, dw0, dw1, d[1][b]);
        if constexpr (MR > 2) add_scaled(f20, f21, i20, i21, dw0, dw1, d[2][b]);
    }
    const __m256 acc[3][2] = {{f00, f01}, {f10, f11}, {f20, f21}};
    store_rows<MR>(y, m, N, n0, ncols, bias, acc);
}

}  // namespace

void qgemm_panel_q4_vnni(float *y, const ActRows &x, const PanelBlockQ4 *w, const float *bias,
                         int M, int N, int p) {
    const int nb = x.K / kQBlock, n0 = p * 16, ncols = N - n0 < 16 ? N - n0 : 16;
    const PanelBlockQ4 *panel = w + size_t(p) * nb;
    int m = 0;
    for (; m + 3 <= M; m += 3) block_q4<3>(y, x, m, panel, bias, N, n0, ncols);
    if (M - m == 2) block_q4<2>(y, x, m, panel, bias, N, n0, ncols);
    if (M - m == 1) block_q4<1>(y, x, m, panel, bias, N, n0, ncols);
}

void qgemm_panel_vnni(float *y, const ActRows &x, const PanelBlockQ8 *w, const float *bias, int M,
                      int N, int p) {
    const int nb = x.K / kQBlock, n0 = p * 16, ncols = N - n0 < 16 ? N - n0 : 16;
    const PanelBlockQ8 *panel = w + size_t(p) * nb;
    int m = 0;
    for (; m + 3 <= M; m += 3) block<3>(y, x, m, panel, bias, N, n0, ncols);
    if (M - m == 2) block<2>(y, x, m, panel, bias, N, n0, ncols);
    if (M - m == 1) block<1>(y, x, m, panel, bias, N, n0, ncols);
}

}  // namespace bh07::quant_detail
#else
#include <cstdlib>
namespace bh07::quant_detail {
// Never called: use_avx_vnni() is false in a build without these kernels.
void qgemm_panel_vnni(float *, const ActRows &, const PanelBlockQ8 *, const float *, int, int,
                      int) {
    std::abort();
}
void qgemm_panel_q4_vnni(float *, const ActRows &, const PanelBlockQ4 *, const float *, int, int,
                         int) {
    std::abort();
}
}  // namespace bh07::quant_detail
#endif
