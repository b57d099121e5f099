// One mixture-of-transformers layer for training: the understanding expert and the action
// expert each own their rows of one packed sequence and their weights; they meet only in the
// joint attention. Forward saves what the backward needs in a MotTape.
//
// Shape legend: S slots of the packed sequence; expert e has M_e rows at slots slot_e[M_e] (each
// slot one expert's), width W_e, MLP width F_e; H query heads, Hk K/V heads, D head width.
//   h1 = RMSNorm(x; in_norm)                 q = QKNorm(h1 Wq^T) -> RoPE     (per head, width D)
//   k = QKNorm(h1 Wk^T) -> RoPE              v = h1 Wv^T
//   a = attention(q, k, v; mask) over all S slots (both experts' rows)
//   x' = x + a Wo^T
//   h2 = RMSNorm(x'; post_norm)              y = x' + (silu(h2 Wg^T) * (h2 Wu^T)) Wd^T
#pragma once

#include <cstdint>

#include "train/buffers.h"
#include "train/layers.h"

namespace bh07 {
class ThreadPool;
namespace train {

struct ExpertParams {  // PyTorch layouts; biases none (Qwen3)
    const float *in_norm, *q, *k, *v, *o, *q_norm, *k_norm, *post_norm, *gate, *up, *down;
};
struct ExpertGrads {  // accumulated (+=); a nullptr member: that weight is frozen
    float *in_norm, *q, *k, *v, *o, *q_norm, *k_norm, *post_norm, *gate, *up, *down;
};

struct MotDims {
    int S, H, Hk, D;
    int M[2], W[2], F[2];  // per expert: 0 understanding, 1 action
    float eps;
    AttnBlocks blocks;  // the samples of the packed sequence
    // attention_block_area / attention_max_block_area of the blocks (when carving: the largest
    // the trainer accepts)
    size_t area, max_area;
};

// Activations one layer's backward needs, carved for the largest dims (buffers.h). Not kept:
// the layer's input (the caller has it: the previous layer's output), the packed attention
// output (gathered into a) and the SwiGLU product (recomputed from g and u).
struct MotTape {
    struct Expert {
        Buf h1, rstd1, qraw, qrstd, kraw, krstd, a, xmid, h2, rstd2, g, u;
    } e[2];
    Buf q, k, v, probs;  // the packed sequence
    void carve(Arena &a, const MotDims &d);
};

// Scratch of the forward and backward, shared by the layers (carved once; threads: the pool's
// size).
struct MotScratch {
    Buf dq, dk, dv, dout, t0[2], t1[2], t2[2], dh[2], dS;
    void carve(Arena &a, const MotDims &d, int threads);
};

// x[e] [M_e, W_e] -> y[e]; slot[e] [M_e]; pos [S] position ids; cos/sin [positions, D/2];
// mask in attention_forward's block layout.
void mot_block_forward(float *const y[2], const float *const x[2], const int32_t *const slot[2],
                       const ExpertParams p[2], const MotDims &d, const int32_t *pos,
                       const float *cos, const float *sin, const uint8_t *mask, MotTape &tape,
                       MotScratch &s, ThreadPool &pool);
// dy[e] -> dx[e] (written); weight gradients accumulated into g[e]; x[e] the forward's input.
void mot_block_backward(float *const dx[2], const float *const dy[2], const float *const x[2],
                        const int32_t *const slot[2], const ExpertParams p[2],
                        const ExpertGrads g[2], const MotDims &d, const int32_t *pos,
                        const float *cos, const float *sin, MotTape &tape, MotScratch &s,
                        ThreadPool &pool);

}  // namespace train
}  // namespace bh07
