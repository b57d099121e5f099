// The posterior branch's Perceiver resampler (training only): K learned queries read the future
// frames' tokens and become the K future embeddings Z, one per prior latent query. The paper
// leaves its shape open; this is the decision (DESIGN of the trainer, README):
//
//   K queries, Nf future tokens, width Hu (the future encoder ends in its own connector copy),
//   h heads (head width Hu/h), MLP width Fr, B blocks; LayerNorms with affine parameters, eps 1e-5;
//   every Linear with a bias.
//   z = queries                                                            [K, Hu]
//   per block:  z += Wo  CrossAttn(Wq LN_q(z), Wk LN_kv(f), Wv LN_kv(f))   (no mask)
//               z += So  SelfAttn(Sqkv LN_s(z))                             (no mask)
//               z += fc2 gelu(fc1 LN_m(z))
//   Z = LN_out(z)
#pragma once

#include <cstdint>
#include <vector>

#include "train/buffers.h"

namespace bh07 {
class ThreadPool;
namespace train {

struct ResamplerBlockParams {
    const float *lnq_w, *lnq_b, *lnkv_w, *lnkv_b, *xq_w, *xq_b, *xk_w, *xk_b, *xv_w, *xv_b, *xo_w,
        *xo_b, *lns_w, *lns_b, *sqkv_w, *sqkv_b, *so_w, *so_b, *lnm_w, *lnm_b, *fc1_w, *fc1_b,
        *fc2_w, *fc2_b;
};
struct ResamplerBlockGrads {
    float *lnq_w, *lnq_b, *lnkv_w, *lnkv_b, *xq_w, *xq_b, *xk_w, *xk_b, *xv_w, *xv_b, *xo_w, *xo_b,
        *lns_w, *lns_b, *sqkv_w, *sqkv_b, *so_w, *so_b, *lnm_w, *lnm_b, *fc1_w, *fc1_b, *fc2_w,
        *fc2_b;
};
struct ResamplerParams {
    const float *queries;  // [K, Hu]
    std::vector<ResamplerBlockParams> blocks;
    const float *lno_w, *lno_b;
};
struct ResamplerGrads {
    float *queries;
    std::vector<ResamplerBlockGrads> blocks;
    float *lno_w, *lno_b;
};
struct ResamplerDims {
    int K, Nf, Hu, heads, Fr, blocks;
    float eps = 1e-5f;
};

// One sample's activations for the backward, carved for the largest Nf.
struct ResamplerTape {
    struct Block {
        Buf z0, lq, lq_mean, lq_rstd, lkv, lkv_mean, lkv_rstd, q, k, v, xprobs, xatt, z1, ls,
            ls_mean, ls_rstd, sq, sk, sv, sprobs, satt, z2, lm, lm_mean, lm_rstd, f1, f1g;
    };
    Buf f;  // the future tokens
    std::vector<Block> blocks;
    Buf z, out_mean, out_rstd;
    void carve(Arena &a, const ResamplerDims &d);
};
// Transient buffers, shared by the samples (threads: the pool's size).
struct ResamplerScratch {
    Buf qkv, dz, tmp, t2, df1g, df1, dqkv, dq, dk, dv, dxk, dxv, dlkv, t3, dS;
    void carve(Arena &a, const ResamplerDims &d, int threads);
};

void resampler_forward(float *Z, const float *future, const ResamplerParams &p,
                       const ResamplerDims &d, ResamplerTape &t, ResamplerScratch &s,
                       ThreadPool &pool);
// dZ -> gradients; dfuture [Nf, Hu] written when not nullptr (the future encoder is frozen, but
// a trainable one would take it).
void resampler_backward(float *dfuture, const float *dZ, const ResamplerParams &p,
                        const ResamplerGrads &g, const ResamplerDims &d, ResamplerTape &t,
                        ResamplerScratch &s, ThreadPool &pool);

}  // namespace train
}  // namespace bh07
