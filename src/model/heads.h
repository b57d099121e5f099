// Small heads on the action expert's width Ha. A = action_dim, Sd = state_dim, T = rows.
//   state encoder:  state [Sd] -> Linear -> ReLU -> Linear -> [Ha]
//   action encoder: x [T, A], bucket [T] -> cat(W1 x, sinusoid(bucket)) [T, 2Ha] -> W2 -> swish
//                   -> W3 -> [T, Ha]
//   sinusoid(b) = [sin(b f_i), cos(b f_i)], f_i = exp(-i ln(1e4) / (Ha/2)), i < Ha/2 (in double)
//   action decoder: h [T, Ha] -> Linear -> ReLU -> Linear -> velocity [T, A]
#pragma once

#include <cstdint>

#include "core/arena.h"
#include "model/model.h"

namespace bh07 {

class ThreadPool;

struct HeadsScratch {
    float *a = nullptr;    // [rows, Ha]
    float *cat = nullptr;  // [rows, 2 Ha]
    void plan(Arena &arena, const HParams &hp, int max_rows);
};

void encode_state(const Model &m, HeadsScratch &s, const float *state, float *out, Exec &ex);
void encode_actions(const Model &m, HeadsScratch &s, const float *x, const int32_t *bucket,
                    int rows, float *out, Exec &ex);
void decode_actions(const Model &m, HeadsScratch &s, const float *h, int rows, float *velocity,
                    Exec &ex);
void timestep_sinusoid(int32_t bucket, int dim, float *out);

}  // namespace bh07
