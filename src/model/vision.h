// Vision encoder: one camera frame -> tokens_per_frame tokens of the understanding width.
//
// Shapes (InternViT layout; D = vit dim, P = patches = (S/p)^2, N = P + CLS, s = shuffle):
//   image [3, S, S] -> patches [P, 3*p*p] -> x [N, D] (+CLS, +pos)
//   24x pre-LN block: x += ls1 * proj(attn(LN1 x)); x += ls2 * fc2(gelu(fc1(LN2 x)))
//   drop CLS -> grid [S/p, S/p, D] -> pixel shuffle [P/s^2, s^2 D] (InternVL order)
//   connector: LN -> Linear -> GELU -> Linear -> out [P/s^2, und_dim]
#pragma once

#include <cstdint>

#include "core/arena.h"
#include "model/model.h"

namespace bh07 {

class ThreadPool;

struct VisionScratch {
    float *image = nullptr, *patches = nullptr, *x = nullptr, *h = nullptr, *qkv = nullptr;
    float *att = nullptr, *mlp = nullptr, *shuffled = nullptr, *conn = nullptr;
    float *attn_scratch = nullptr;
    size_t attn_scratch_per_thread = 0;

    void plan(Arena &arena, const HParams &hp, int n_threads);
};

// image: [3, S, S] preprocessed. out: [tokens_per_frame, und_dim].
void encode_frame(const Model &m, VisionScratch &s, const float *image, float *out, Exec &ex);

// The ViT output before pixel shuffle and connector, for tests: [P, D] (CLS dropped).
const float *vision_last_hidden(const VisionScratch &s, const HParams &hp);

}  // namespace bh07
