// AVX-VNNI int8 GEMM panel kernel for q8_0 weights repacked at load (PanelBlockQ8). Compiled with
// -mavx2 -mfma -mf16c -mavxvnni (this file only); called only when the CPU has AVX-VNNI.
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
        __m256 s = _mm256_set1_ps(d[0][b]);
        f00 = _mm256_fmadd_ps(_mm256_cvtepi32_ps(i00), _mm256_mul_ps(dw0, s), f00);
        f01 = _mm256_fmadd_ps(_mm256_cvtepi32_ps(i01), _mm256_mul_ps(dw1, s), f01);
        if constexpr (MR > 1) {
            s = _mm256_set1_ps(d[1][b]);
            f10 = _mm256_fmadd_ps(_mm256_cvtepi32_ps(i10), _mm256_mul_ps(dw0, s), f10);
            f11 = _mm256_fmadd_ps(_mm256_cvtepi32_ps(i11), _mm256_mul_ps(dw1, s), f11);
        }
        if constexpr (MR > 2) {
            s = _mm256_set1_ps(d[2][b]);
            f20 = _mm256_fmadd_ps(_mm256_cvtepi32_ps(i20), _mm256_mul_ps(dw0, s), f20);
            f21 = _mm256_fmadd_ps(_mm256_cvtepi32_ps(i21), _mm256_mul_ps(dw1, s), f21);
        }
    }
    const __m256 acc[3][2] = {{f00, f01}, {f10, f11}, {f20, f21}};
    for (int r = 0; r < MR; ++r) {
        alignas(32) float out[16];
        _mm256_store_ps(out, acc[r][0]);
        _mm256_store_ps(out + 8, acc[r][1]);
        float *yr = y + size_t(m + r) * N + n0;
        for (int j = 0; j < ncols; ++j) yr[j] = out[j] + (bias ? bias[n0 + j] : 0.0f);
    }
}

}  // namespace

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
void qgemm_panel_vnni(float *, const ActRows &, const PanelBlockQ8 *, const float *, int, int,
                      int) {
    std::abort();  // never called: use_avx_vnni() is false in a build without this kernel
}
}  // namespace bh07::quant_detail
#endif
