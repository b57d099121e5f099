// The vision encoder and connector for training (model/vision.h has the inference forward and the
// facts of both layouts):
//   S image side, p patch, g = S/p grid, P = g^2 patches, N = P (+ 1 CLS first) tokens, D width,
//   F MLP width, h heads, t frames per tubelet; shuffle s = 2: T = P / 4 tokens of width 4D; Hu
//   connector output.
//   patches [P, 3 t p p] (column order c, frame, ky, kx: the conv weight's) -> Linear
//   -> InternViT: prepend CLS, add positions | V-JEPA 2.1: add the modality embedding
//   -> layers: x += ls1 * proj(attn(LN1 x)); x += ls2 * fc2(gelu(fc1(LN2 x)))
//      (V-JEPA: no layer scale; q, k rotated by the 3-D RoPE, core/rope3d.h)
//   -> (V-JEPA: final LN) -> drop CLS -> pixel shuffle -> LN -> Linear -> GELU -> Linear -> [T, Hu]
// Parameter gradients accumulate (nullptr members: frozen, e.g. the posterior's future encoder).
#pragma once

#include <cstdint>
#include <vector>

#include "train/buffers.h"

namespace bh07 {
class ThreadPool;
namespace train {

struct VitLayerParams {
    const float *n1w, *n1b, *qkvw, *qkvb, *projw, *projb, *ls1, *n2w, *n2b, *fc1w, *fc1b, *fc2w,
        *fc2b, *ls2;
};
struct VitLayerGrads {
    float *n1w, *n1b, *qkvw, *qkvb, *projw, *projb, *ls1, *n2w, *n2b, *fc1w, *fc1b, *fc2w, *fc2b,
        *ls2;
};
// nullptr for what the layout has not (InternViT: modality, fn_*; V-JEPA: cls, pos, ls1, ls2).
struct VisionParams {
    const float *cls = nullptr, *patch_w = nullptr, *patch_b = nullptr, *pos = nullptr;
    const float *modality = nullptr;
    std::vector<VitLayerParams> layers;
    const float *fn_w = nullptr, *fn_b = nullptr;  // the final LayerNorm
    const float *cln_w = nullptr, *cln_b = nullptr, *c1w = nullptr, *c1b = nullptr, *c2w = nullptr,
                *c2b = nullptr;  // connector
};
struct VisionGrads {
    float *cls = nullptr, *patch_w = nullptr, *patch_b = nullptr, *pos = nullptr;
    float *modality = nullptr;
    std::vector<VitLayerGrads> layers;
    float *fn_w = nullptr, *fn_b = nullptr;
    float *cln_w = nullptr, *cln_b = nullptr, *c1w = nullptr, *c1b = nullptr, *c2w = nullptr,
          *c2b = nullptr;
};
struct VisionDims {
    int S, p, D, F, heads, layers, Hu;
    float ln_eps, conn_eps;
    bool vjepa = false;     // the V-JEPA 2.1 layout (else InternViT's)
    int t = 1;              // frames per tubelet
    bool modality = false;  // V-JEPA: a modality embedding added to every token
    int rope_grid = 0;      // V-JEPA: the grid its rotary positions were trained at (0: none)
    float rope_theta = 1e4f;
    int g() const { return S / p; }
    int P() const { return g() * g(); }
    int cls() const { return vjepa ? 0 : 1; }
    int N() const { return P() + cls(); }
    int T() const { return P() / 4; }
    int pp() const { return 3 * t * p * p; }                     // one patch row
    int axis_dims() const { return 2 * ((D / heads / 3) / 2); }  // rope3d, per axis
};

// One image's activations for the backward (carved per context image).
struct VisionTape {
    struct Layer {
        Buf x, h1, mean1, rstd1, q, k, v, probs, att, proj, x1, h2, mean2, rstd2, f1,
            f2;  // f1: pre-GELU
    };
    Buf patches, x;        // patch rows; the last layer's output (after the final LN)
    Buf xf, fmean, frstd;  // V-JEPA: the final LN's input and statistics
    std::vector<Layer> layers;
    Buf shuffled, sn, smean, srstd, c1, c1g;
    void carve(Arena &a, const VisionDims &d);
};
// Transient buffers of the forward and backward, shared by every image (threads: the pool's size).
struct VisionScratch {
    Buf qkv, dc1g, dc1, dsn, dsh, dx, dx1, tmp, df2, dpart, datt, dq, dk, dv, df1g, df1, dqkv,
        dpatch, dS;
    Buf rope_cos, rope_sin;  // V-JEPA: the rotary tables (core/rope3d.h), filled when carved
    void carve(Arena &a, const VisionDims &d, int threads);
};

// frames: d.t pointers to [3, S, S] images, oldest first (one tubelet).
void vision_forward(float *out, const float *const *frames, const VisionParams &w,
                    const VisionDims &d, VisionTape &t, VisionScratch &s, ThreadPool &pool);
// dout [T, Hu] -> weight gradients; dframes [t, 3, S, S] written when not nullptr.
void vision_backward(float *dframes, const float *dout, const VisionParams &w, const VisionGrads &g,
                     const VisionDims &d, VisionTape &t, VisionScratch &s, ThreadPool &pool);

}  // namespace train
}  // namespace bh07
