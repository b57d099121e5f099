// Block-quantised weights in ggml's layouts, and their dot products with activations quantised on
// the fly.
//
//   q8_0 block (34 bytes): f16 d; int8 q[32]            x_i = d * q_i,        d = max|x| / 127
//   q4_0 block (18 bytes): f16 d; uint8 qs[16]          x_i = d * (n_i - 8),  d = x_amax / -8
//        n_i = low nibble of qs[i] for i < 16, high nibble of qs[i - 16] for i >= 16
//
// Activations are quantised to q8_0 per row (the same block of 32), so a block's dot product is
// an exact int32 sum scaled once by d_w * d_x. Blocks are summed in order in float: the result
// never depends on threads; it may differ between the portable and the AVX2 path by rounding.
#pragma once

#include <cstddef>
#include <cstdint>

#include "base/weight_type.h"

namespace bh07 {

constexpr int kQBlock = 32;

struct BlockQ8_0 {
    uint16_t d;  // IEEE half
    int8_t q[kQBlock];
};
struct BlockQ4_0 {
    uint16_t d;
    uint8_t qs[kQBlock / 2];
};
static_assert(sizeof(BlockQ8_0) == 34, "ggml q8_0 layout");
static_assert(sizeof(BlockQ4_0) == 18, "ggml q4_0 layout");

// n must be a multiple of 32.
void quantize_row_q8_0(const float *x, BlockQ8_0 *out, int n);
void quantize_row_q4_0(const float *x, BlockQ4_0 *out, int n);
void dequantize_row_q8_0(const BlockQ8_0 *in, float *x, int n);
void dequantize_row_q4_0(const BlockQ4_0 *in, float *x, int n);

// Activations quantised on the fly, one row of K values: K/32 float scales, K/32 int32 negated
// block sums of the quantised values (-sum q), then K int8 values (x_i ~= d[i/32] * q[i], d =
// max|x| / 127 over the block). Unlike weights, the scale is kept in float: it costs nothing to
// store and removes one rounding. The sums let the VNNI kernels (unsigned weights) take out their
// offset.
struct ActRows {
    uint8_t *base = nullptr;
    int K = 0;
    size_t blocks() const { return size_t(K / kQBlock); }
    size_t row_bytes() const { return blocks() * 8 + size_t(K); }
    const float *d(int m) const {
        return reinterpret_cast<const float *>(base + size_t(m) * row_bytes());
    }
    const int32_t *neg_sums(int m) const {
        return reinterpret_cast<const int32_t *>(base + size_t(m) * row_bytes() + blocks() * 4);
    }
    const int8_t *q(int m) const {
        return reinterpret_cast<const int8_t *>(base + size_t(m) * row_bytes() + blocks() * 8);
    }
};
// Block b's scale and negated sum go to d[b * step] and neg_sums[b * step], its 32 values to
// q + b * q_step: ActRows' layout with the defaults, ActGroups' with its steps.
void quantize_activation_row(const float *x, int K, float *d, int32_t *neg_sums, int8_t *q,
                             int step = 1, int q_step = kQBlock);
namespace quant_detail {
// The same, bytes identical, with AVX2 (call only if the CPU has it).
void quantize_activation_row_avx2(const float *x, int K, float *d, int32_t *neg_sums, int8_t *q,
                                  int step = 1, int q_step = kQBlock);
}  // namespace quant_detail

// The same quantised activations for the AVX-512 VNNI kernel, rows in groups of kRows: a group's
// block b holds d[kRows] (f32), neg_sums[kRows] (int32), then q[kRows][32], so every operand of a
// block is one pointer plus a constant (with ActRows' per-row pointers, 6 rows need 18 address
// registers). The rows of a last group past M are never written or read.
struct ActGroups {
    static constexpr int kRows = 6;
    static constexpr size_t kBlockBytes = kRows * (8 + kQBlock);
    uint8_t *base = nullptr;
    int K = 0;
    size_t blocks() const { return size_t(K / kQBlock); }
    size_t group_bytes() const { return blocks() * kBlockBytes; }
    static int groups(int M) { return (M + kRows - 1) / kRows; }
    const uint8_t *block(int g, size_t b) const {
        return base + size_t(g) * group_bytes() + b * kBlockBytes;
    }
};
// Row m of x's groups from the row x_row (K values), with one of the row quantisers above (the
// same bytes as ActRows would hold).
using QuantizeRowFn = void (*)(const float *, int, float *, int32_t *, int8_t *, int, int);
void quantize_group_row(const ActGroups &x, int m, const float *x_row, QuantizeRowFn quantize);

// Weights repacked at load for the VNNI kernels (256- and 512-bit read the same panels). vpdpbusd
// multiplies unsigned by signed bytes: the weights are made the unsigned operand and the
// activations stay signed, so a 4-byte group of activations can be broadcast straight from memory.
// Per panel of 16 output columns and per block of 32 k: the 16 scales (f32), then the weights in
// groups of 4 k per column, the operand layout of vpdpbusd (one 64-byte row per group).
// Panel p, block b is at index p * (K / 32) + b.
//
// q8_0: the int8 weights plus 128 (w ^ 0x80). The kernel removes the offset by starting each
// block's accumulators at -128 * (sum of the row's quantised activations in the block), made from
// ActRows' negated sums by one shift (a broadcast from memory and a shift, no scalar work).
struct PanelBlockQ8 {
    static constexpr int kOffsetShift = 7;  // weights carry +128
    float d[16];
    uint8_t q[8][16][4];  // [k / 4 within the block][column][k % 4]
};
static_assert(sizeof(PanelBlockQ8) == 576, "panel block layout");
size_t panel_q8_blocks(int N, int K);
void repack_q8_0_panels(const BlockQ8_0 *w, int N, int K, PanelBlockQ8 *out);

// q8_0 for the AArch64 sdot kernel, which multiplies signed by signed bytes: the same layout with
// the int8 weights as they are (no offset to remove).
struct PanelBlockS8 {
    float d[16];
    int8_t q[8][16][4];  // [k / 4 within the block][column][k % 4]
};
static_assert(sizeof(PanelBlockS8) == 576, "panel block layout");
void repack_q8_0_panels_signed(const BlockQ8_0 *w, int N, int K, PanelBlockS8 *out);

// q4_0: the nibbles (0..15, value = d * (n - 8)) as they are, 4-k group h in the low nibble and
// group h + 4 in the high nibble; the -8 offset is removed the same way.
struct PanelBlockQ4 {
    static constexpr int kOffsetShift = 3;  // nibbles carry +8
    float d[16];
    uint8_t qs[4][16][4];  // [h][column][k % 4]: low = k 4h + t, high = k 4(h + 4) + t
};
static_assert(sizeof(PanelBlockQ4) == 320, "panel block layout");
inline size_t panel_q4_blocks(int N, int K) {
    return panel_q8_blocks(N, K);
}
void repack_q4_0_panels(const BlockQ4_0 *w, int N, int K, PanelBlockQ4 *out);

// Columns [n0, n1) of y [M, N] = act x (dequantised weights w [N, K])^T + bias, for q8_0 or
// q4_0 weights (type as ggml ids 8, 2).
namespace quant_detail {
void qgemm_tile_generic(float *y, const ActRows &x, const void *w, WeightType type,
                        const float *bias, int M, int N, int n0, int n1);
void qgemm_tile_avx2(float *y, const ActRows &x, const void *w, WeightType type, const float *bias,
                     int M, int N, int n0, int n1);
// Panel p (16 columns) of y, all M rows, from repacked weights. Call only if the CPU has the
// instructions (cpu_has_avx_vnni / cpu_has_avx512_vnni).
void qgemm_panel_avxvnni(float *y, const ActRows &x, const PanelBlockQ8 *w, const float *bias,
                         int M, int N, int p);
void qgemm_panel_avxvnni(float *y, const ActRows &x, const PanelBlockQ4 *w, const float *bias,
                         int M, int N, int p);
// Panels p .. p + np - 1 (np 1 or 2), M rows, from activations in groups (x.base at group 0).
void qgemm_panel_avx512vnni(float *y, const ActGroups &x, const PanelBlockQ8 *w, const float *bias,
                            int M, int N, int p, int np = 1);
void qgemm_panel_avx512vnni(float *y, const ActGroups &x, const PanelBlockQ4 *w, const float *bias,
                            int M, int N, int p, int np = 1);
// Panel p, all M rows, by AArch64 sdot (call only if cpu_has_neon_dotprod()). Each block's int32
// sum is exact; it is added to its output as fma(float(sum), d_w * d_x, acc), blocks in order.
void qgemm_panel_neon_dot(float *y, const ActRows &x, const PanelBlockS8 *w, const float *bias,
                          int M, int N, int p);
void qgemm_panel_neon_dot(float *y, const ActRows &x, const PanelBlockQ4 *w, const float *bias,
                          int M, int N, int p);
}  // namespace quant_detail

}  // namespace bh07
