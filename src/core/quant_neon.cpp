// AArch64 sdot int8 kernel (compiled with the dot-product extension; called only when the CPU has
// it, cpu_has_neon_dotprod). Weights are repacked at load into 16-column panels per block of 32 k
// (quant.h: PanelBlockS8 for q8_0, PanelBlockQ4 for q4_0, PanelBlockQ4K for q4_k); activations
// are ActRows (q8_0 per row, float scales).
//
//   w.q[g][j][t]   weight of column j at k = 4 g + t   (g 0..7; 16 bytes = 4 columns x 4 k)
//   xa, xb         a row's 32 activations of the block, k 0..15 and 16..31 (lane g % 4 = k 4g..)
//   iacc[r][c]     the block's exact int32 sums: 4 rows x 8 columns (two halves of a panel)
//   facc[r][c]     the outputs: fma(float(iacc), d_w * d_x, facc), blocks in order (q4_k then
//                  adds fma(float(-sum x), m_w * d_x, facc))
//
// vdotq_laneq_s32(acc, w, x, lane) adds, per column i, the 4 products of w's bytes 4i..4i+3 with
// x's bytes 4 lane..4 lane+3: one instruction per 4 columns x 4 k. A block of 4 rows x 8 columns
// holds 8 int and 8 float accumulators, 8 activation and 2 weight registers. Every loop over
// rows is unrolled: a rolled one keeps the accumulator arrays on the stack.
#include <cstddef>

#include "core/quant.h"

#if defined(BH07_HAVE_DOTPROD_TU)
#include <arm_neon.h>

namespace bh07::quant_detail {

namespace {

constexpr int kRows = 4;  // rows per block
constexpr int kHalf = 8;  // columns per block: half a panel

// The block's weights for k group G (both halves' 4-column registers), q8_0 or q4_0.
struct S8Weights {
    const PanelBlockS8 &b;
    int c0;  // first column of the half
    template <int G>
    void at(int8x16_t &w0, int8x16_t &w1) const {
        w0 = vld1q_s8(&b.q[G][c0][0]);
        w1 = vld1q_s8(&b.q[G][c0 + 4][0]);
    }
    const float *d() const { return b.d + c0; }
};
struct Q4Weights {
    const PanelBlockQ4 &b;
    int c0;
    // Group G < 4 is the low nibbles of qs[G], G >= 4 the high nibbles of qs[G - 4]; nibbles
    // carry +8.
    template <int G>
    void at(int8x16_t &w0, int8x16_t &w1) const {
        const uint8x16_t r0 = vld1q_u8(&b.qs[G % 4][c0][0]), r1 = vld1q_u8(&b.qs[G % 4][c0 + 4][0]);
        const int8x16_t eight = vdupq_n_s8(8);
        if constexpr (G < 4) {
            const uint8x16_t lo = vdupq_n_u8(0x0f);
            w0 = vsubq_s8(vreinterpretq_s8_u8(vandq_u8(r0, lo)), eight);
            w1 = vsubq_s8(vreinterpretq_s8_u8(vandq_u8(r1, lo)), eight);
        } else {
            w0 = vsubq_s8(vreinterpretq_s8_u8(vshrq_n_u8(r0, 4)), eight);
            w1 = vsubq_s8(vreinterpretq_s8_u8(vshrq_n_u8(r1, 4)), eight);
        }
    }
    const float *d() const { return b.d + c0; }
};
// q4_k: q4_0's panel nibbles without the offset (0..15 are valid signed bytes), its own scales.
struct Q4KWeights {
    const PanelBlockQ4K &b;
    int c0;
    template <int G>
    void at(int8x16_t &w0, int8x16_t &w1) const {
        const uint8x16_t r0 = vld1q_u8(&b.q.qs[G % 4][c0][0]);
        const uint8x16_t r1 = vld1q_u8(&b.q.qs[G % 4][c0 + 4][0]);
        if constexpr (G < 4) {
            const uint8x16_t lo = vdupq_n_u8(0x0f);
            w0 = vreinterpretq_s8_u8(vandq_u8(r0, lo));
            w1 = vreinterpretq_s8_u8(vandq_u8(r1, lo));
        } else {
            w0 = vreinterpretq_s8_u8(vshrq_n_u8(r0, 4));
            w1 = vreinterpretq_s8_u8(vshrq_n_u8(r1, 4));
        }
    }
    const float *d() const { return b.q.d + c0; }
    const float *m() const { return b.m + c0; }
};

// k group G of MR rows: activations of G < 4 in xa, the rest in xb, lane G % 4.
template <int G, int MR, class W>
inline void dot_group(const W &w, const int8x16_t (&xa)[MR], const int8x16_t (&xb)[MR],
                      int32x4_t (&iacc)[MR][2]) {
    int8x16_t w0, w1;
    w.template at<G>(w0, w1);
#pragma GCC unroll 4
    for (int r = 0; r < MR; ++r) {
        const int8x16_t xv = G < 4 ? xa[r] : xb[r];
        iacc[r][0] = vdotq_laneq_s32(iacc[r][0], w0, xv, G % 4);
        iacc[r][1] = vdotq_laneq_s32(iacc[r][1], w1, xv, G % 4);
    }
}

// Rows m0 .. m0 + MR - 1, columns c0 .. c0 + 7 of panel p (ncols of them inside N).
template <int MR, class Block, class Weights>
void half_block(float *y, const ActRows &x, const Block *panel, const float *bias, int N, int m0,
                int n0, int c0, int ncols) {
    const int nb = x.K / kQBlock;
    float32x4_t facc[MR][2];
#pragma GCC unroll 4
    for (int r = 0; r < MR; ++r) facc[r][0] = facc[r][1] = vdupq_n_f32(0.0f);
    for (int b = 0; b < nb; ++b) {
        const Weights w{panel[b], c0};
        int8x16_t xa[MR], xb[MR];
        int32x4_t iacc[MR][2];
#pragma GCC unroll 4
        for (int r = 0; r < MR; ++r) {
            const int8_t *q = x.q(m0 + r) + b * kQBlock;
            xa[r] = vld1q_s8(q);
            xb[r] = vld1q_s8(q + 16);
            iacc[r][0] = iacc[r][1] = vdupq_n_s32(0);
        }
        dot_group<0>(w, xa, xb, iacc);
        dot_group<1>(w, xa, xb, iacc);
        dot_group<2>(w, xa, xb, iacc);
        dot_group<3>(w, xa, xb, iacc);
        dot_group<4>(w, xa, xb, iacc);
        dot_group<5>(w, xa, xb, iacc);
        dot_group<6>(w, xa, xb, iacc);
        dot_group<7>(w, xa, xb, iacc);
        const float32x4_t d0 = vld1q_f32(w.d()), d1 = vld1q_f32(w.d() + 4);
#pragma GCC unroll 4
        for (int r = 0; r < MR; ++r) {
            const float dx = x.d(m0 + r)[b];
            facc[r][0] = vfmaq_f32(facc[r][0], vcvtq_f32_s32(iacc[r][0]), vmulq_n_f32(d0, dx));
            facc[r][1] = vfmaq_f32(facc[r][1], vcvtq_f32_s32(iacc[r][1]), vmulq_n_f32(d1, dx));
            if constexpr (kPanelHasMins<Block>) {  // - m * sum(x): m * d_x * neg_sum
                const float32x4_t ns = vdupq_n_f32(float(x.neg_sums(m0 + r)[b]));
                facc[r][0] = vfmaq_f32(facc[r][0], ns, vmulq_n_f32(vld1q_f32(w.m()), dx));
                facc[r][1] = vfmaq_f32(facc[r][1], ns, vmulq_n_f32(vld1q_f32(w.m() + 4), dx));
            }
        }
    }
    const int cols = ncols - c0 < kHalf ? ncols - c0 : kHalf;
    float b8[kHalf] = {};  // a ragged panel's bias, padded (never read past N)
    if (bias)
        for (int j = 0; j < cols; ++j) b8[j] = bias[n0 + c0 + j];
#pragma GCC unroll 4
    for (int r = 0; r < MR; ++r) {
        float out[kHalf];
        vst1q_f32(out, vaddq_f32(facc[r][0], vld1q_f32(b8)));
        vst1q_f32(out + 4, vaddq_f32(facc[r][1], vld1q_f32(b8 + 4)));
        float *yr = y + size_t(m0 + r) * N + n0 + c0;
        for (int j = 0; j < cols; ++j) yr[j] = out[j];
    }
}

template <int MR, class Block, class Weights>
void rows_tail(float *y, const ActRows &x, const Block *panel, const float *bias, int N, int m0,
               int n0, int c0, int ncols, int rows) {
    if constexpr (MR > 0) {
        if (rows == MR)
            return half_block<MR, Block, Weights>(y, x, panel, bias, N, m0, n0, c0, ncols);
        rows_tail<MR - 1, Block, Weights>(y, x, panel, bias, N, m0, n0, c0, ncols, rows);
    }
}

template <class Block, class Weights>
void panel(float *y, const ActRows &x, const Block *w, const float *bias, int M, int N, int p) {
    const int nb = x.K / kQBlock, n0 = p * 16, ncols = N - n0 < 16 ? N - n0 : 16;
    const Block *blocks = w + size_t(p) * nb;
    for (int c0 = 0; c0 < ncols; c0 += kHalf) {
        int m = 0;
        for (; m + kRows <= M; m += kRows)
            half_block<kRows, Block, Weights>(y, x, blocks, bias, N, m, n0, c0, ncols);
        if (m < M)
            rows_tail<kRows - 1, Block, Weights>(y, x, blocks, bias, N, m, n0, c0, ncols, M - m);
    }
}

}  // namespace

void qgemm_panel_neon_dot(float *y, const ActRows &x, const PanelBlockS8 *w, const float *bias,
                          int M, int N, int p) {
    panel<PanelBlockS8, S8Weights>(y, x, w, bias, M, N, p);
}

void qgemm_panel_neon_dot(float *y, const ActRows &x, const PanelBlockQ4 *w, const float *bias,
                          int M, int N, int p) {
    panel<PanelBlockQ4, Q4Weights>(y, x, w, bias, M, N, p);
}

void qgemm_panel_neon_dot(float *y, const ActRows &x, const PanelBlockQ4K *w, const float *bias,
                          int M, int N, int p) {
    panel<PanelBlockQ4K, Q4KWeights>(y, x, w, bias, M, N, p);
}

}  // namespace bh07::quant_detail

#endif  // BH07_HAVE_DOTPROD_TU
