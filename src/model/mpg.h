// MPG: the official policy's refinement pass for checkpoints trained with use_mpg
// (BeingH/model/beingvla.py get_action, BeingH/model/layers.py MPGEnhancement). Sampling runs
// once as usual; then, refinement_iters times, it runs again from fresh noise with every
// denoising step's action features pulled towards the previous pass's clean actions:
//
//   T chunk rows, Ha action width, Hu understanding width, M projections, lambda, tau
//   prepare (per pass):  c = action_encoder(previous actions, bucket 0)           [T, Ha]
//                        a = LN(action_proj(c)) ; pooled = mean over rows of a    [Hu]
//   refine (per step):   s = [state row; act_to_und(f)]  with f the step's action
//                            features [T, Ha]; the state row is zero: the official
//                            code reads it from the understanding stream, where an
//                            expert model never puts the state                     [1+T, Hu]
//                        o = obs_proj(s) ; n = LN(o)                               [1+T, Hu]
//                        D = mean_k mean_i (n_i . d_k - pooled . d_k)^2 over unit
//                            directions d_k                                        (scalar)
//                        g = exp(-D / tau)
//                        f = und_to_act(s[1:] + lambda * enhancement_proj(g * o[1:]))  [T, Ha]
//
// LN has no affine parameters. The official code draws the directions unseeded on every call;
// here they are elements of the sample seed's counter-based stream (core/rng.h), so a seed
// gives one answer and the reference can take the same directions.
#pragma once

#include <cstdint>

#include "core/arena.h"
#include "model/heads.h"
#include "model/model.h"

namespace bh07 {

struct MpgScratch {
    float *clean = nullptr;           // [T, Ha]
    float *pooled = nullptr;          // [Hu]
    float *s = nullptr;               // [1+T, Hu]
    float *o = nullptr;               // [1+T, Hu]
    float *n = nullptr;               // [1+T, Hu]
    float *e = nullptr;               // [T, Hu]
    float *dirs = nullptr;            // [M, Hu]
    int32_t *zero_buckets = nullptr;  // [T]
    void plan(Arena &arena, const HParams &hp);
};

// actions [T, A]: the finished pass's actions.
void mpg_prepare(const Model &m, MpgScratch &s, HeadsScratch &h, const float *actions, Exec &ex);
// features [T, Ha] in place; directions are elements dir_first .. of seed's normal stream.
void mpg_refine(const Model &m, MpgScratch &s, float *features, uint64_t seed, uint64_t dir_first,
                Exec &ex);

}  // namespace bh07
