// Row-wise kernels. Shapes: x [rows, dim] row-major unless stated. All may run in place (y == x).
// Reductions (means, variances) are accumulated in double in a fixed order.
#pragma once

#include <cstddef>

namespace bh07 {

class ThreadPool;

// y = (x - mean) / sqrt(var + eps) * w + b      (biased variance, as torch.nn.LayerNorm; w and b
// may be nullptr: a LayerNorm without affine parameters)
void layer_norm(float *y, const float *x, const float *w, const float *b, int rows, int dim,
                float eps, ThreadPool &pool);
// y = x / sqrt(mean(x^2) + eps) * w               (Qwen3 RMSNorm; also used per head for QK-norm)
void rms_norm(float *y, const float *x, const float *w, int rows, int dim, float eps,
              ThreadPool &pool);
// The same on one row, for passes that fuse it with other per-row work (the same bits).
void rms_norm_row(float *y, const float *x, const float *w, int dim, float eps);
// x += y, then y = rms_norm(x) * w: a residual add and the next norm in one pass over the rows
// (the bits of add_inplace followed by rms_norm).
void add_rms_norm(float *x, float *y, const float *w, int rows, int dim, float eps,
                  ThreadPool &pool);

// Element-wise activations, split over the pool in fixed chunks (a value never depends on the
// chunking, so results are the same for any thread count).
void gelu_inplace(float *x, size_t n, ThreadPool &pool);  // exact (erf) GELU
void silu_inplace(float *x, size_t n, ThreadPool &pool);  // x * sigmoid(x), a.k.a. swish
// gate = silu(gate) * up: SwiGLU in one pass over memory instead of two (the kernel of the table
// in core/gemm.h, silu_mul_kernel; matmul_swiglu fuses it into the products).
void silu_mul_inplace(float *gate, const float *up, size_t n, ThreadPool &pool);
void relu_inplace(float *x, size_t n);
void add_inplace(float *y, const float *x, size_t n);  // y += x
void scale_add_inplace(float *y, const float *s, const float *x, int rows,
                       int dim);  // y += s*x per row

namespace ops_detail {
// gate[i] = silu(gate[i]) * up[i], i < n: the portable form (Eigen's vector exp on 16 values at a
// time, the last ones padded, so a value's result never depends on where it sits), the AVX2 one
// (call only if cpu_has_avx2_fma()) and the AVX-512 one (only if use_avx512()); the vector ones
// take e^x from softmax's kernels. silu(x) = x / (1 + e^-x).
void silu_mul_generic(float *gate, const float *up, size_t n);
void silu_mul_avx2(float *gate, const float *up, size_t n);
void silu_mul_avx512(float *gate, const float *up, size_t n);
}  // namespace ops_detail

// Rotary embedding table: cos/sin [n_pos, head_dim/2], angle = pos * theta^(-2i/head_dim),
// computed in double and rounded once.
void rope_table(float *cos_out, float *sin_out, int n_pos, int head_dim, double theta);
// Rotate-half RoPE on one token's heads: x [n_heads, head_dim], table rows for its position.
void rope_apply(float *x, int n_heads, int head_dim, const float *cos_row, const float *sin_row);

}  // namespace bh07
