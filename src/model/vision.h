// Vision encoder: one tubelet (vit.tubelet consecutive frames of one camera; a single frame for
// InternViT) -> tokens_per_frame tokens of the understanding width.
//
// Shapes (D = vit dim, P = patches = (S/p)^2, N = P (+ CLS), t = tubelet, s = shuffle):
//   frames t x [3, S, S] -> patches [P, 3*t*p*p] (columns c, frame, ky, kx: the conv's order)
//   -> x [N, D] = patches W^T + b (+CLS, +learned pos | +modality embedding)
//   L x pre-LN block: x += ls1 * proj(attn(LN1 x)); x += ls2 * fc2(gelu(fc1(LN2 x)))
//     (rope3d: q and k rotated per head before attention; no layer scale in V-JEPA)
//   (final LN) -> drop CLS -> grid [S/p, S/p, D] -> pixel shuffle [P/s^2, s^2 D] (InternVL order)
//   connector: LN -> Linear -> GELU -> Linear -> out [P/s^2, und_dim]
//
// V-JEPA 2.1 (Meta's app/vjepa_2_1 VisionTransformer, the facts this file relies on):
//   * tokenizer: a Conv3d of kernel = stride = (t, p, p) with bias; t = 2 is the video tokenizer
//     (patch_embed, video_mod_embed), t = 1 the image one (patch_embed_img, img_mod_embed). The
//     modality embedding [D] is added to every token; there is no CLS and no position table.
//   * blocks: LayerNorm eps 1e-6 with bias, qkv Linear with bias, 16 heads of 64 for ViT-L,
//     softmax(q k^T / sqrt(head_dim)), proj with bias, MLP fc1 -> exact GELU -> fc2 (its
//     use_silu=False; wide_silu only shapes a SwiGLU, unused), no layer scale, no drop path.
//   * 3-D RoPE: token i of a clip of g x g patches per time step sits at time i / g^2, height
//     (i mod g^2) / g, width i mod g. Each head's first 3 * r dimensions (r = 2 * ((hd / 3) / 2):
//     20 of 64 for ViT-L; the last 4 unrotated) rotate in three slices — time, height, width —
//     by position * theta^(-2j / r) for pair j, the pairs being adjacent dimensions (2j, 2j+1):
//     (x0, x1) -> (x0 cos - x1 sin, x1 cos + x0 sin); theta = 1e4. With interpolate_rope the
//     height and width positions are scaled by (16 - 1) / (g - 1) (the 256 px pretraining grid).
//   * output: norms_block[-1] (a LayerNorm) on the last block's output.
//
// bh07's choices for H0.7 (the paper does not say): each tubelet is encoded as a clip of its own
// (time position 0), so a tubelet's tokens depend on its frames only and are cached (the window,
// session.h); the tokens reach the understanding expert as InternViT's do, through a pixel
// shuffle (vit.pixel_shuffle; 2: 14 x 14 patches at 224 px -> 49 tokens) and the MLP connector.
#pragma once

#include <cstdint>

#include "core/arena.h"
#include "model/model.h"

namespace bh07 {

class ThreadPool;

struct VisionScratch {
    float *image = nullptr;                          // the newest frame, preprocessed [3, S, S]
    float *rope_cos = nullptr, *rope_sin = nullptr;  // rope3d: [P, 3, r / 2] per token and axis
    float *patches = nullptr, *x = nullptr, *h = nullptr, *qkv = nullptr;
    float *att = nullptr, *mlp = nullptr, *shuffled = nullptr, *conn = nullptr;
    float *attn_scratch = nullptr;
    size_t attn_scratch_per_thread = 0;

    // Everything but the rotary tables lives in `step` alone (core/arena.h): one push.
    void plan(Arena &arena, const HParams &hp, int n_threads, int step);
};

// frames: vit.tubelet pointers to preprocessed [3, S, S] frames, oldest first.
// out: [tokens_per_frame, und_dim].
void encode_tubelet(const Model &m, VisionScratch &s, const float *const *frames, float *out,
                    Exec &ex);

// The ViT output before pixel shuffle and connector, for tests: [P, D] (CLS dropped); valid
// until the arena's other users of the push's step run (a forward).
const float *vision_last_hidden(const VisionScratch &s, const HParams &hp);

}  // namespace bh07
