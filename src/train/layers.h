// Training layers: one forward/backward pair per layer, f32, in llm.c's manner — plain loops, a
// shape legend, the math written where it runs. Backward passes ACCUMULATE parameter gradients
// (dW += ...) so gradient accumulation over micro-batches is a sum, and WRITE input gradients
// (dx = ...) unless a comment says otherwise.
//
// Determinism: every parallel task owns a disjoint set of outputs and reduces in a fixed order,
// so results are bitwise identical for any thread count.
//
// Shape legend
//   M  rows (tokens)            K  input width           N  output width
//   S  tokens of a sequence     H  query heads           Hk key/value heads (H % Hk == 0)
//   D  head width               F  MLP width
//   x [M, K], W [N, K] (PyTorch's Linear layout), b [N], y [M, N]
#pragma once

#include <cstddef>
#include <cstdint>

namespace bh07 {

class ThreadPool;

namespace train {

// y = x W^T + b (b may be nullptr)
void linear_forward(float *y, const float *x, const float *W, const float *b, int M, int K, int N,
                    ThreadPool &pool);
// dx = dy W (dx may be nullptr: no gradient wanted); dW += dy^T x; db += sum_rows dy (dW / db may
// be nullptr for a frozen layer).
void linear_backward(float *dx, float *dW, float *db, const float *dy, const float *x,
                     const float *W, int M, int K, int N, ThreadPool &pool);

// y = x / sqrt(mean(x^2) + eps) * w, rows of width K; rstd [M] saved for the backward.
void rmsnorm_forward(float *y, float *rstd, const float *x, const float *w, int M, int K, float eps,
                     ThreadPool &pool);
void rmsnorm_backward(float *dx, float *dw, const float *dy, const float *x, const float *w,
                      const float *rstd, int M, int K, ThreadPool &pool);

// y = (x - mean) * rstd * w + b (w, b may be nullptr: no affine); mean, rstd [M] saved.
void layernorm_forward(float *y, float *mean, float *rstd, const float *x, const float *w,
                       const float *b, int M, int K, float eps, ThreadPool &pool);
void layernorm_backward(float *dx, float *dw, float *db, const float *dy, const float *x,
                        const float *w, const float *mean, const float *rstd, int M, int K,
                        ThreadPool &pool);

// h = silu(g) * u over n elements (SwiGLU); the backward writes dg and du.
void swiglu_forward(float *h, const float *g, const float *u, size_t n);
void swiglu_backward(float *dg, float *du, const float *dh, const float *g, const float *u,
                     size_t n);

// Exact (erf) GELU over n elements.
void gelu_forward(float *y, const float *x, size_t n);
void gelu_backward(float *dx, const float *dy, const float *x, size_t n);

// Rotate-half RoPE on x [S, heads, D] in place, cos/sin [positions, D/2], pos [S]; the backward
// rotates the gradient back (the transpose of the rotation), in place.
void rope_forward(float *x, const int32_t *pos, const float *cos, const float *sin, int S,
                  int heads, int D);
void rope_backward(float *dx, const int32_t *pos, const float *cos, const float *sin, int S,
                   int heads, int D);

// Masked multi-head attention with grouped K/V, Sq queries over Sk keys (self-attention over a
// packed sequence: Sq = Sk = S; cross-attention: queries of their own), in blocks: the query rows
// [blocks.q[b], blocks.q[b+1]) attend only to the keys [blocks.k[b], blocks.k[b+1]), as the samples
// of a packed batch (a block-diagonal mask) do, so nothing is computed or stored between samples.
//   q [Sq, H*D], k, v [Sk, Hk*D], out [Sq, H*D];
//   mask: nullptr (every key visible) or, per block, [q_b, k_b] bytes (1: query i may attend to
//   key j; every row needs one), the blocks one after another;
//   probs [H, P] saved for the backward, P = attention_block_area (head h's block b at
//   h * P + the areas of the blocks before b): the softmax of q k^T / sqrt(D).
struct AttnBlocks {
    int n = 1;
    const int32_t *q = nullptr, *k = nullptr;  // n + 1 starts each; nullptr: one block of all
};
size_t attention_block_area(const AttnBlocks &b, int Sq, int Sk);
// The largest block's area: attention_backward's scratch is pool.size() times it.
size_t attention_max_block_area(const AttnBlocks &b, int Sq, int Sk);
void attention_forward(float *out, float *probs, const float *q, const float *k, const float *v,
                       const uint8_t *mask, int Sq, int Sk, int H, int Hk, int D,
                       const AttnBlocks &blocks, ThreadPool &pool);
// Writes dq [Sq, H*D], dk, dv [Sk, Hk*D]; scratch: pool.size() * attention_max_block_area floats.
void attention_backward(float *dq, float *dk, float *dv, const float *dout, const float *probs,
                        const float *q, const float *k, const float *v, int Sq, int Sk, int H,
                        int Hk, int D, const AttnBlocks &blocks, float *scratch, ThreadPool &pool);

}  // namespace train
}  // namespace bh07
