// Block-quantised weights in ggml's layouts, and their dot products with activations quantised on
// the fly.
//
//   q8_0 block (34 bytes): f16 d; int8 q[32]            x_i = d * q_i,        d = max|x| / 127
//   q4_0 block (18 bytes): f16 d; uint8 qs[16]          x_i = d * (n_i - 8),  d = x_amax / -8
//        n_i = low nibble of qs[i] for i < 16, high nibble of qs[i - 16] for i >= 16
//   q4_k super-block (144 bytes, 256 values): f16 d, dmin; uint8 scales[12]; uint8 qs[128]
//        8 sub-blocks of 32, sub-block j with a 6-bit scale s_j and min m_j (q4_k_scale_min):
//        x_i = d * s_j * n_i - dmin * m_j, n_i 0..15; values 64c .. 64c + 31 (sub-block 2c) are
//        the low nibbles of qs[32c .. 32c + 31], values 64c + 32 .. 64c + 63 (2c + 1) the high ones
//
// Activations are quantised to q8_0 per row (the same block of 32), so a block's dot product is
// an exact int32 sum scaled once by d_w * d_x. Blocks are summed in order in float: the result
// never depends on threads; it may differ between the portable and the AVX2 path by rounding.
#pragma once

#include <cstddef>
#include <cstdint>
#include <type_traits>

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
constexpr int kQ4KBlock = 256;  // values per q4_k super-block
struct BlockQ4K {
    uint16_t d, dmin;    // IEEE half: the scales of the sub-blocks' scales and mins
    uint8_t scales[12];  // 8 x (6-bit scale, 6-bit min), packed
    uint8_t qs[kQ4KBlock / 2];
};
static_assert(sizeof(BlockQ8_0) == 34, "ggml q8_0 layout");
static_assert(sizeof(BlockQ4_0) == 18, "ggml q4_0 layout");
static_assert(sizeof(BlockQ4K) == 144, "ggml q4_k layout");

// n must be a multiple of 32.
void quantize_row_q8_0(const float *x, BlockQ8_0 *out, int n);
void quantize_row_q4_0(const float *x, BlockQ4_0 *out, int n);
void dequantize_row_q8_0(const BlockQ8_0 *in, float *x, int n);
void dequantize_row_q4_0(const BlockQ4_0 *in, float *x, int n);
// n must be a multiple of 256. Each sub-block's scale and min are searched for the least squared
// error, then the 8 are rounded to 6 bits against the super-block's d and dmin (quant.cpp).
void quantize_row_q4_k(const float *x, BlockQ4K *out, int n);
void dequantize_row_q4_k(const BlockQ4K *in, float *x, int n);
// Sub-block j's (0..7) 6-bit scale and min, as ggml packs them: j < 4 in the low 6 bits of bytes j
// and j + 4; j >= 4 in the nibbles of byte j + 4, with their top 2 bits in the top 2 bits of
// bytes j - 4 (scale) and j (min).
void q4_k_scale_min(const BlockQ4K &b, int j, int *scale, int *min);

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

// q8_0 for the AArch64 sdot kernel, which multiplies signed by signed bytes, and the AVX2 kernel,
// which multiplies |w| by the activations with w's signs: the same layout with the int8 weights
// as they are (no offset to remove).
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

// q4_k: the q4_0 panel of each sub-block of 32 (its scale d * s_j as the panel's d, its nibbles
// as they are, without an offset) and the 16 columns' mins dmin * m_j. Both products are exact in
// float (11 by 6 bits). A block adds float(sum n * q_x) * (d * d_x) and float(-sum q_x) * (min *
// d_x) to each output: the sum of the activations is the one ActRows keeps.
struct PanelBlockQ4K {
    PanelBlockQ4 q;  // q.d: the sub-block scales; q.qs: nibbles 0..15
    float m[16];
};
static_assert(sizeof(PanelBlockQ4K) == 384, "panel block layout");
void repack_q4_k_panels(const BlockQ4K *w, int N, int K, PanelBlockQ4K *out);
// What the panel kernels ask of a block type: whether it carries mins (its int32 sums then start
// at 0, with no offset to remove) and where its 16 column scales are.
template <class Block>
constexpr bool kPanelHasMins = std::is_same_v<Block, PanelBlockQ4K>;
template <class Block>
const float *panel_scales(const Block &b) {
    if constexpr (kPanelHasMins<Block>)
        return b.q.d;
    else
        return b.d;
}

// q4_k for the block-dot-product tiles: each row's sub-blocks of 32 as scale, min and q4_0's
// nibble order (value = d * n - m), K / 32 per row.
struct BlockQ4KSub {
    float d, m;
    uint8_t qs[kQBlock / 2];
};
static_assert(sizeof(BlockQ4KSub) == 24, "q4_k sub-block layout");
void repack_q4_k_rows(const BlockQ4K *w, int N, int K, BlockQ4KSub *out);

// Columns [n0, n1) of y [M, N] = act x (dequantised weights w [N, K])^T + bias, for q8_0 or
// q4_0 weights as stored (type as ggml ids 8, 2), or q4_k as BlockQ4KSub rows (type 12).
namespace quant_detail {
void qgemm_tile_generic(float *y, const ActRows &x, const void *w, WeightType type,
                        const float *bias, int M, int N, int n0, int n1);
// Panel p (16 columns) of y, all M rows, from repacked weights. Call only if the CPU has the
// instructions (cpu_has_avx_vnni / cpu_has_avx512_vnni).
void qgemm_panel_avxvnni(float *y, const ActRows &x, const PanelBlockQ8 *w, const float *bias,
                         int M, int N, int p);
void qgemm_panel_avxvnni(float *y, const ActRows &x, const PanelBlockQ4 *w, const float *bias,
                         int M, int N, int p);
void qgemm_panel_avxvnni(float *y, const ActRows &x, const PanelBlockQ4K *w, const float *bias,
                         int M, int N, int p);
// Panels p .. p + np - 1 (any np >= 1), M rows, from activations in groups (x.base at group 0).
void qgemm_panel_avx512vnni(float *y, const ActGroups &x, const PanelBlockQ8 *w, const float *bias,
                            int M, int N, int p, int np = 1);
void qgemm_panel_avx512vnni(float *y, const ActGroups &x, const PanelBlockQ4 *w, const float *bias,
                            int M, int N, int p, int np = 1);
void qgemm_panel_avx512vnni(float *y, const ActGroups &x, const PanelBlockQ4K *w, const float *bias,
                            int M, int N, int p, int np = 1);
// Panel p, all M rows, by AVX2 maddubs (call only if cpu_has_avx2_fma()): the same sums and the
// same bits as the VNNI and sdot kernels.
void qgemm_panel_avx2(float *y, const ActRows &x, const PanelBlockS8 *w, const float *bias, int M,
                      int N, int p);
void qgemm_panel_avx2(float *y, const ActRows &x, const PanelBlockQ4 *w, const float *bias, int M,
                      int N, int p);
void qgemm_panel_avx2(float *y, const ActRows &x, const PanelBlockQ4K *w, const float *bias, int M,
                      int N, int p);
// Panel p, all M rows, by AArch64 sdot (call only if cpu_has_neon_dotprod()). Each block's int32
// sum is exact; it is added to its output as fma(float(sum), d_w * d_x, acc), blocks in order.
void qgemm_panel_neon_dot(float *y, const ActRows &x, const PanelBlockS8 *w, const float *bias,
                          int M, int N, int p);
void qgemm_panel_neon_dot(float *y, const ActRows &x, const PanelBlockQ4 *w, const float *bias,
                          int M, int N, int p);
void qgemm_panel_neon_dot(float *y, const ActRows &x, const PanelBlockQ4K *w, const float *bias,
                          int M, int N, int p);
}  // namespace quant_detail

}  // namespace bh07
