// The vision encoder and connector for training (model/vision.h has the inference forward):
//   S image side, p patch, g = S/p grid, P = g^2 patches, N = P + 1 tokens (CLS first), D width,
//   F MLP width, h heads; shuffle s = 2: T = P / 4 tokens of width 4D; Hu connector output.
//   patches [P, 3 p p] (column order c, ky, kx: the conv weight's) -> Linear -> prepend CLS,
//   add positions -> layers: x += ls1 * proj(attn(LN1 x)); x += ls2 * fc2(gelu(fc1(LN2 x)))
//   -> drop CLS -> pixel shuffle -> LN -> Linear -> GELU -> Linear -> [T, Hu]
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
struct VisionParams {
    const float *cls, *patch_w, *patch_b, *pos;
    std::vector<VitLayerParams> layers;
    const float *cln_w, *cln_b, *c1w, *c1b, *c2w, *c2b;  // connector
};
struct VisionGrads {
    float *cls, *patch_w, *patch_b, *pos;
    std::vector<VitLayerGrads> layers;
    float *cln_w, *cln_b, *c1w, *c1b, *c2w, *c2b;
};
struct VisionDims {
    int S, p, D, F, heads, layers, Hu;
    float ln_eps, conn_eps;
    int g() const { return S / p; }
    int P() const { return g() * g(); }
    int N() const { return P() + 1; }
    int T() const { return P() / 4; }
};

// One image's activations for the backward (carved per context image).
struct VisionTape {
    struct Layer {
        Buf x, h1, mean1, rstd1, q, k, v, probs, att, proj, x1, h2, mean2, rstd2, f1,
            f2;  // f1: pre-GELU
    };
    Buf patches, x;  // patch rows; the last layer's output
    std::vector<Layer> layers;
    Buf shuffled, sn, smean, srstd, c1, c1g;
    void carve(Arena &a, const VisionDims &d);
};
// Transient buffers of the forward and backward, shared by every image (threads: the pool's size).
struct VisionScratch {
    Buf qkv, dc1g, dc1, dsn, dsh, dx, dx1, tmp, df2, dpart, datt, dq, dk, dv, df1g, df1, dqkv,
        dpatch, dS;
    void carve(Arena &a, const VisionDims &d, int threads);
};

void vision_forward(float *out, const float *image, const VisionParams &w, const VisionDims &d,
                    VisionTape &t, VisionScratch &s, ThreadPool &pool);
// dout [T, Hu] -> weight gradients; dimage [3, S, S] written when not nullptr.
void vision_backward(float *dimage, const float *dout, const VisionParams &w, const VisionGrads &g,
                     const VisionDims &d, VisionTape &t, VisionScratch &s, ThreadPool &pool);

}  // namespace train
}  // namespace bh07
