// NEON f32 panel kernel for AArch64 (NEON is part of the base architecture: no flag, and no
// run-time check but BH07_KERNEL), reading f32 panels, or f16/bf16 panels widened to f32 as they
// are loaded. The algorithm of gemm_tile.inc written with intrinsics, so the block stays in
// registers:
//
//   panel[k][16]  weights of 16 output columns at depth k (pack_f32_panels / pack_half_panels)
//   x[r][k]       5 rows of activations
//   acc[r][4]     5 x 16 outputs in 20 of the 32 q registers
//
// A k step is 4 weight loads, 5 broadcasts and 20 FMAs (6 rows need 34 registers with the x
// values GCC keeps: two accumulators then go to the stack every step). The last M % 5 rows take
// one smaller block. Each output is one fused multiply-add chain in k order (vfmaq_f32 rounds
// once, as std::fma does), then the bias is added: the same bits as the x86 FMA kernels, and the
// same for a 16-bit panel as for the f32 panel of its widened values (widening is exact).
#include <cstddef>

#include "core/gemm.h"

#if defined(BH07_HAVE_NEON_TU)
#include <arm_neon.h>

namespace bh07::gemm_detail {

namespace {

constexpr int kPanel = 16, kMr = 5;

// Row k of a panel (16 weights) as four f32 vectors, from f32, f16 or bf16 panels.
struct F32Panel {
    const float *w;
    void at(int k, float32x4_t (&b)[4]) const {
        const float *p = w + size_t(k) * kPanel;
        for (int j = 0; j < 4; ++j) b[j] = vld1q_f32(p + 4 * j);
    }
};
struct F16Panel {
    const uint16_t *w;
    void at(int k, float32x4_t (&b)[4]) const {
        const uint16_t *p = w + size_t(k) * kPanel;
        for (int j = 0; j < 4; ++j) b[j] = vcvt_f32_f16(vreinterpret_f16_u16(vld1_u16(p + 4 * j)));
    }
};
struct BF16Panel {
    const uint16_t *w;
    void at(int k, float32x4_t (&b)[4]) const {
        const uint16_t *p = w + size_t(k) * kPanel;
        for (int j = 0; j < 4; ++j)
            b[j] = vreinterpretq_f32_u32(vshll_n_u16(vld1_u16(p + 4 * j), 16));
    }
};

// MR rows (1..5) x 16 columns. Every loop over the accumulators is unrolled: one rolled loop
// would keep the array on the stack, with a store per FMA.
template <int MR, class Panel>
void block(float *y, const float *x, Panel panel, const float *bias, int N, int K, int n0,
           int ncols) {
    float32x4_t acc[MR][4];
#pragma GCC unroll 8
    for (int r = 0; r < MR; ++r)
#pragma GCC unroll 4
        for (int j = 0; j < 4; ++j) acc[r][j] = vdupq_n_f32(0.0f);
    for (int k = 0; k < K; ++k) {
        float32x4_t b[4];
        panel.at(k, b);
#pragma GCC unroll 8
        for (int r = 0; r < MR; ++r) {
            const float32x4_t xv = vld1q_dup_f32(x + size_t(r) * K + k);
#pragma GCC unroll 4
            for (int j = 0; j < 4; ++j) acc[r][j] = vfmaq_f32(acc[r][j], xv, b[j]);
        }
    }
#pragma GCC unroll 8
    for (int r = 0; r < MR; ++r) {
        float out[kPanel];
#pragma GCC unroll 4
        for (int j = 0; j < 4; ++j) vst1q_f32(out + 4 * j, acc[r][j]);
        float *yr = y + size_t(r) * N;
        for (int j = 0; j < ncols; ++j) yr[n0 + j] = out[j] + (bias ? bias[n0 + j] : 0.0f);
    }
}

#include "core/gemm_rows.inc"

}  // namespace

void panel_neon(float *y, const float *x, const float *packed, const float *bias, int M, int N,
                int K, int p, int np) {
    f32_panels(y, x, packed, bias, M, N, K, p, np);
}

void panel_half_neon(float *y, const float *x, const uint16_t *packed, bool bf16, const float *bias,
                     int M, int N, int K, int p, int np) {
    half_panels(y, x, packed, bf16, bias, M, N, K, p, np);
}

}  // namespace bh07::gemm_detail

#endif  // BH07_HAVE_NEON_TU
