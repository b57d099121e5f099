// NEON f32 panel kernel for AArch64 (NEON is part of the base architecture: no flag, and no
// run-time check but BH07_KERNEL). The algorithm of gemm_tile.inc written with intrinsics, so
// the block stays in registers:
//
//   panel[k][16]  weights of 16 output columns at depth k (pack_f32_panels)
//   x[r][k]       5 rows of activations
//   acc[r][4]     5 x 16 outputs in 20 of the 32 q registers
//
// A k step is 4 weight loads, 5 broadcasts and 20 FMAs (6 rows need 34 registers with the x
// values GCC keeps: two accumulators then go to the stack every step). The last M % 5 rows take
// one smaller block. Each output is one fused multiply-add chain in k order (vfmaq_f32 rounds once,
// as std::fma does), then the bias is added: the same bits as the x86 FMA kernels.
#include <cstddef>

#include "core/gemm.h"

#if defined(BH07_HAVE_NEON_TU)
#include <arm_neon.h>

namespace bh07::gemm_detail {

namespace {

constexpr int kPanel = 16, kMr = 5;

template <int MR>
void panel_block(float *y, const float *x, const float *panel, const float *bias, int N, int K,
                 int n0, int ncols) {
    // Every loop over acc is unrolled: one rolled loop would keep the array on the stack, with a
    // store per FMA.
    float32x4_t acc[MR][4];
#pragma GCC unroll 8
    for (int r = 0; r < MR; ++r)
#pragma GCC unroll 4
        for (int j = 0; j < 4; ++j) acc[r][j] = vdupq_n_f32(0.0f);
    for (int k = 0; k < K; ++k) {
        const float *b = panel + size_t(k) * kPanel;
        const float32x4_t w0 = vld1q_f32(b), w1 = vld1q_f32(b + 4), w2 = vld1q_f32(b + 8),
                          w3 = vld1q_f32(b + 12);
#pragma GCC unroll 8
        for (int r = 0; r < MR; ++r) {
            const float32x4_t xv = vld1q_dup_f32(x + size_t(r) * K + k);
            acc[r][0] = vfmaq_f32(acc[r][0], xv, w0);
            acc[r][1] = vfmaq_f32(acc[r][1], xv, w1);
            acc[r][2] = vfmaq_f32(acc[r][2], xv, w2);
            acc[r][3] = vfmaq_f32(acc[r][3], xv, w3);
        }
    }
    // The bias of a ragged panel is read into a padded copy, never past N.
    float b16[kPanel] = {};
    if (bias)
        for (int j = 0; j < ncols; ++j) b16[j] = bias[n0 + j];
#pragma GCC unroll 8
    for (int r = 0; r < MR; ++r) {
        float out[kPanel];
#pragma GCC unroll 4
        for (int j = 0; j < 4; ++j)
            vst1q_f32(out + 4 * j, vaddq_f32(acc[r][j], vld1q_f32(b16 + 4 * j)));
        float *yr = y + size_t(r) * N + n0;
        for (int j = 0; j < ncols; ++j) yr[j] = out[j];
    }
}

template <int MR>
void rows_tail(float *y, const float *x, const float *panel, const float *bias, int N, int K,
               int n0, int ncols, int rows) {
    if constexpr (MR > 0) {
        if (rows == MR) return panel_block<MR>(y, x, panel, bias, N, K, n0, ncols);
        rows_tail<MR - 1>(y, x, panel, bias, N, K, n0, ncols, rows);
    }
}

}  // namespace

void panel_neon(float *y, const float *x, const float *packed, const float *bias, int M, int N,
                int K, int p, int np) {
    for (int q = p; q < p + np; ++q) {
        const int n0 = q * kPanel, ncols = N - n0 < kPanel ? N - n0 : kPanel;
        const float *panel = packed + size_t(q) * K * kPanel;
        int m = 0;
        for (; m + kMr <= M; m += kMr)
            panel_block<kMr>(y + size_t(m) * N, x + size_t(m) * K, panel, bias, N, K, n0, ncols);
        if (m < M)
            rows_tail<kMr - 1>(y + size_t(m) * N, x + size_t(m) * K, panel, bias, N, K, n0, ncols,
                               M - m);
    }
}

}  // namespace bh07::gemm_detail

#endif  // BH07_HAVE_NEON_TU
