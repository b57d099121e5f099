// Matrix products against weight matrices stored as PyTorch Linear weights.
//
// Shapes: x [M, K] row-major (one token per row), w [N, K] row-major (out_features x
// in_features) in f32, f16, bf16, q8_0, q4_0 or q4_k, bias [N] or NULL, y [M, N]:
//   y = x w^T + bias.
// f32 weights are used pre-packed in panels of 16 columns (pack_f32_panels, done once at load);
// an unpacked f32 matrix takes a plain, slow loop.
// Quantised weights: x is first quantised to q8_0 per row (into Exec::act_q), then each output
// is a sum of exact int8 block dot products. Work is split into fixed tiles of output columns,
// so the sum order of every output element is the same for any thread count. The kernel path
// (portable, the x86 ones or NEON) is picked once at run time (core/cpu.h).
#pragma once

#include <cstddef>
#include <cstdint>

#include "base/weight_type.h"

namespace bh07 {

class ThreadPool;

struct WeightMatrix {
    const void *data = nullptr;
    WeightType type = WeightType::kF32;
    int rows = 0;                    // N (out features)
    int cols = 0;                    // K (in features)
    const float *packed = nullptr;   // f32 only: the same weights in 16-column panels
    const void *packed_q = nullptr;  // f16/bf16/q8_0/q4_0/q4_k: the kernels' own copy, when they
                                     // read one (WeightKernels::make_copy)
    const float *f32() const { return static_cast<const float *>(data); }
};

// Floats needed by the packed copy of an N x K f32 matrix, and the packing itself.
size_t packed_f32_floats(int N, int K);
void pack_f32_panels(const float *w, int N, int K, float *out);

// f16 or bf16 weights kept in 16 bits for the AVX2 kernel: the f32 panel layout, 2 bytes each.
size_t packed_half_count(int N, int K);
void pack_half_panels(const uint16_t *w, int N, int K, uint16_t *out);

// bf16 weights kept as bf16 for the AVX-512 BF16 kernel: 16-column panels of k
// pairs, panel[p][k / 2][j][k % 2] = w[16 p + j][k], zero-padded.
size_t packed_bf16_halves(int N, int K);
void pack_bf16_panels(const uint16_t *w, int N, int K, uint16_t *out);

// What a matrix product needs besides its operands: the pool, and scratch for activations
// converted on the fly (activation_scratch_bytes(max M, max K) bytes: q8_0 blocks or bf16 pairs,
// whichever the weights take; none for f32 weights).
struct Exec {
    ThreadPool &pool;
    uint8_t *act_q = nullptr;
    size_t act_q_bytes = 0;
};

// One task of a product: panels [p, p + np) of 16 output columns (the last may be partial) and rows
// [m0, m0 + rows). Each output is computed whole by one task.
struct ProductTask {
    int p = 0, np = 0, m0 = 0, rows = 0;
};
// How a product's work is cut: `groups` groups of `per` panels, times `chunks` chunks of `chunk`
// rows (task t: chunk t / groups, group t % groups). A row's result does not depend on the rows
// or columns it is grouped with, so neither the cut nor the threads change any value.
struct ProductSplit {
    int per = 1, panels = 0, groups = 0, chunk = 0, chunks = 0;
    int tasks() const { return groups * chunks; }
    ProductTask task(int t, int M) const;
};

// One table decides the kernels: a row per stored weight type, chosen once per process from the
// CPU's paths (core/cpu.h), as ggml-cpu's type_traits are. The loader, matmul and the benchmarks
// read it; nothing else asks the CPU about weights.
struct WeightKernels {
    const char *name;
    bool quantised;  // ggml blocks: q8_0/q4_0 (32, f16 scale) or q4_k (256, f16 d and dmin);
                     // the loader checks their scales
    // The kernels' own copy of a Linear weight: its bytes (nullptr: none; the kernels read the
    // stored tensor, or `widen` says they take f32 panels) and how it is made (src 2-byte
    // aligned; the matrix then points packed_q at it).
    size_t (*copy_bytes)(int N, int K);
    void (*make_copy)(const void *src, int N, int K, void *out);
    bool widen;  // the loader widens the tensor to f32 (f32 panels for a Linear weight)
    bool converts_activations;  // products quantise or round x on the fly (Exec::act_q)
    // y = x w^T + bias for w of this type as the loader leaves it, in three parts: x [M, K]
    // converted into Exec::act_q as w's kernels read it (nullptr where they read x itself; the
    // result depends on w's type, K and whether it has its copy, never on its values), the cut of
    // the work (sized for the pool's threads; it changes no value), and one task of it. matmul runs
    // them; so do the fused products below, which convert x once for several matrices.
    void (*convert)(const float *x, const WeightMatrix &w, int M, Exec &ex);
    ProductSplit (*split)(const WeightMatrix &w, int M, int threads);
    void (*run)(float *y, const float *x, const WeightMatrix &w, const float *bias, int M,
                const ProductTask &t, Exec &ex);
};
// nullptr for a type this build does not run.
const WeightKernels *weight_kernels(WeightType type);

// The same table's vector width for attention's row kernels (core/attention.cpp): 16 (AVX-512),
// 8 (AVX2), 4 (NEON) or 1 (the portable loops); a head takes the widest that divides its
// dimension.
int attention_row_width();
// Whether masked attention's lane kernels can run on bf16 operands (AVX-512 BF16:
// attention_bf16.cpp); a session chooses them (core/attention.h: bf16_attention_available).
bool attention_bf16_lanes();

size_t activation_scratch_bytes(int max_rows, int max_cols);

void matmul(float *y, const float *x, const WeightMatrix &w, const float *bias, int M, Exec &ex);

// Several products of one x, y_i = x w_i^T + bias_i (q, k and v of one layer): x converted once
// and every product's tasks in one parallel region. The results are matmul's, bit for bit. Where
// the matrices differ in type, K or whether they have their copy, or n is over 4, it is n matmul
// calls.
struct MatmulOut {
    float *y;
    const WeightMatrix *w;
    const float *bias;
};
void matmul_shared_x(const MatmulOut *outs, int n, const float *x, int M, Exec &ex);

// The SwiGLU of an MLP, gate := silu(x w_gate^T) * (x w_up^T) (up is scratch, left holding
// x w_up^T): x converted once, and each task computes one block of both products and then that
// block's SwiGLU, while it is in L1, instead of a third region passing over both. The results are
// matmul, matmul, silu_mul_inplace's, bit for bit (and are computed so where the two matrices
// differ in type, shape or copy).
void matmul_swiglu(float *gate, float *up, const float *x, const WeightMatrix &w_gate,
                   const WeightMatrix &w_up, int M, Exec &ex);

// The same table's element-wise kernel for SwiGLU: gate[i] = silu(gate[i]) * up[i] for i < n,
// each result a function of its two inputs only (not of i or n), so silu_mul_inplace's fixed
// chunks and matmul_swiglu's blocks give the same bits.
using SiluMulFn = void (*)(float *gate, const float *up, size_t n);
SiluMulFn silu_mul_kernel();

namespace gemm_detail {
// Computes the columns of packed panels p .. p + np - 1 of y (16 each) for all M rows. A task
// takes as many panels as its kernel holds in registers (Chosen::f32_panels in gemm.cpp: 2 for
// AVX-512, 1 otherwise); the kernels that hold one loop over the rest.
using PanelFn = void (*)(float *y, const float *x, const float *packed, const float *bias, int M,
                         int N, int K, int p, int np);
void panel_generic(float *y, const float *x, const float *packed, const float *bias, int M, int N,
                   int K, int p, int np = 1);
void panel_avx2(float *y, const float *x, const float *packed, const float *bias, int M, int N,
                int K, int p, int np = 1);
// f16/bf16 panels (pack_half_panels) widened as they are loaded: the same products as panel_avx2
// on the widened values, bit for bit (call only if the CPU has AVX2, FMA and F16C).
void panel_half_avx2(float *y, const float *x, const uint16_t *packed, bool bf16, const float *bias,
                     int M, int N, int K, int p, int np = 1);
// The same two with one zmm per panel row, two panels at a time and all of k per block
// (gemm_avx512.cpp; call only if use_avx512(); np 1 or 2): the same bits as the AVX2 ones (each
// output the same FMA chain in k order).
void panel_avx512(float *y, const float *x, const float *packed, const float *bias, int M, int N,
                  int K, int p, int np = 1);
void panel_half_avx512(float *y, const float *x, const uint16_t *packed, bool bf16,
                       const float *bias, int M, int N, int K, int p, int np = 1);
// AArch64 NEON (gemm_neon.cpp; call only if cpu_has_neon()): 5 x 16 blocks, each output one
// fused multiply-add chain in k order, as the x86 FMA kernels compute it.
void panel_neon(float *y, const float *x, const float *packed, const float *bias, int M, int N,
                int K, int p, int np = 1);
// f16/bf16 panels (pack_half_panels) widened as loaded: panel_neon's bits on the widened values.
void panel_half_neon(float *y, const float *x, const uint16_t *packed, bool bf16, const float *bias,
                     int M, int N, int K, int p, int np = 1);
// bf16 (gemm_bf16.cpp; call only if use_avx512_bf16()): x as ceil(K/2) bf16 pairs per row.
void convert_row_bf16(const float *x, int K, uint16_t *out);
void panel_avx512bf16(float *y, const uint16_t *x, const uint16_t *packed, const float *bias, int M,
                      int N, int K, int p);
}  // namespace gemm_detail

}  // namespace bh07
