// The action expert's small heads for training (model/heads.h has their inference forms).
//   two-layer (state encoder, action decoder): x [M, I] -> Linear -> ReLU -> Linear -> [M, O]
//   action encoder: x [T, A], bucket [T] -> cat(W1 x, sinusoid(bucket)) [T, 2H] -> W2 -> SiLU
//                   -> W3 -> [T, H]
// Parameter gradients accumulate (nullptr: frozen); input gradients are written (nullptr: none).
#pragma once

#include <cstdint>

#include "train/buffers.h"

namespace bh07 {
class ThreadPool;
namespace train {

struct LinearParams {
    const float *w, *b;
};
struct LinearGrads {
    float *w, *b;
};

// The heads are small (rows of the chunk): each tape carries its backward's scratch too.
struct TwoLayerTape {
    Buf x, h, dh;  // input, hidden after the ReLU, its gradient
    void carve(Arena &a, int M, int I, int Hd);
};
void two_layer_forward(float *y, const float *x, LinearParams l1, LinearParams l2, int M, int I,
                       int Hd, int O, TwoLayerTape &t, ThreadPool &pool);
void two_layer_backward(float *dx, const float *dy, LinearParams l1, LinearParams l2,
                        LinearGrads g1, LinearGrads g2, int M, int I, int Hd, int O,
                        TwoLayerTape &t, ThreadPool &pool);

struct ActionEncoderTape {
    Buf x, cat, z, s;  // input, [W1 x | sinusoid], W2 output, SiLU of it
    Buf a, ds, dcat;   // W1 x; scratch of the backward
    void carve(Arena &a, int T, int A, int H);
};
void action_encoder_forward(float *y, const float *x, const int32_t *bucket, LinearParams w1,
                            LinearParams w2, LinearParams w3, int T, int A, int H,
                            ActionEncoderTape &t, ThreadPool &pool);
void action_encoder_backward(float *dx, const float *dy, LinearParams w1, LinearParams w2,
                             LinearParams w3, LinearGrads g1, LinearGrads g2, LinearGrads g3, int T,
                             int A, int H, ActionEncoderTape &t, ThreadPool &pool);

}  // namespace train
}  // namespace bh07
