#include "train/heads.h"

#include <cmath>
#include <cstring>

#include "model/heads.h"
#include "train/layers.h"

namespace bh07::train {

void TwoLayerTape::carve(Arena &a, int M, int I, int Hd) {
    x = carve_f(a, size_t(M) * I), h = carve_f(a, size_t(M) * Hd), dh = carve_f(a, size_t(M) * Hd);
}

void ActionEncoderTape::carve(Arena &ar, int T, int A, int H) {
    const size_t TH = size_t(T) * H;
    x = carve_f(ar, size_t(T) * A), cat = carve_f(ar, 2 * TH), z = carve_f(ar, TH);
    s = carve_f(ar, TH), a = carve_f(ar, TH), ds = carve_f(ar, TH), dcat = carve_f(ar, 2 * TH);
}

void two_layer_forward(float *y, const float *x, LinearParams l1, LinearParams l2, int M, int I,
                       int Hd, int O, TwoLayerTape &t, ThreadPool &pool) {
    std::memcpy(t.x.data(), x, sizeof(float) * size_t(M) * I);
    linear_forward(t.h.data(), x, l1.w, l1.b, M, I, Hd, pool);
    for (size_t i = 0; i < size_t(M) * Hd; ++i) t.h[i] = t.h[i] > 0.0f ? t.h[i] : 0.0f;
    linear_forward(y, t.h.data(), l2.w, l2.b, M, Hd, O, pool);
}

// ReLU's gradient passes where its output is positive.
void two_layer_backward(float *dx, const float *dy, LinearParams l1, LinearParams l2,
                        LinearGrads g1, LinearGrads g2, int M, int I, int Hd, int O,
                        TwoLayerTape &t, ThreadPool &pool) {
    float *dh = t.dh.data();
    linear_backward(dh, g2.w, g2.b, dy, t.h.data(), l2.w, M, Hd, O, pool);
    for (size_t i = 0; i < size_t(M) * Hd; ++i)
        if (t.h[i] <= 0.0f) dh[i] = 0.0f;
    linear_backward(dx, g1.w, g1.b, dh, t.x.data(), l1.w, M, I, Hd, pool);
}

void action_encoder_forward(float *y, const float *x, const int32_t *bucket, LinearParams w1,
                            LinearParams w2, LinearParams w3, int T, int A, int H,
                            ActionEncoderTape &t, ThreadPool &pool) {
    std::memcpy(t.x.data(), x, sizeof(float) * size_t(T) * A);
    float *a = t.a.data();
    linear_forward(a, x, w1.w, w1.b, T, A, H, pool);
    for (int r = 0; r < T; ++r) {
        float *c = t.cat.data() + size_t(r) * 2 * H;
        std::memcpy(c, a + size_t(r) * H, sizeof(float) * size_t(H));
        timestep_sinusoid(bucket[r], H, c + H);
    }
    linear_forward(t.z.data(), t.cat.data(), w2.w, w2.b, T, 2 * H, H, pool);
    for (size_t i = 0; i < size_t(T) * H; ++i) t.s[i] = t.z[i] / (1.0f + std::exp(-t.z[i]));
    linear_forward(y, t.s.data(), w3.w, w3.b, T, H, H, pool);
}

void action_encoder_backward(float *dx, const float *dy, LinearParams w1, LinearParams w2,
                             LinearParams w3, LinearGrads g1, LinearGrads g2, LinearGrads g3, int T,
                             int A, int H, ActionEncoderTape &t, ThreadPool &pool) {
    float *ds = t.ds.data(), *dcat = t.dcat.data(), *da = t.a.data();  // a is not needed again
    linear_backward(ds, g3.w, g3.b, dy, t.s.data(), w3.w, T, H, H, pool);
    for (size_t i = 0; i < size_t(T) * H; ++i) {  // silu'(z) = s (1 + z (1 - s)), s = sigmoid(z)
        const float sg = 1.0f / (1.0f + std::exp(-t.z[i]));
        ds[i] *= sg * (1.0f + t.z[i] * (1.0f - sg));
    }
    linear_backward(dcat, g2.w, g2.b, ds, t.cat.data(), w2.w, T, 2 * H, H, pool);
    for (int r = 0; r < T; ++r)  // the sinusoid half has no parameters
        std::memcpy(da + size_t(r) * H, dcat + size_t(r) * 2 * H, sizeof(float) * size_t(H));
    linear_backward(dx, g1.w, g1.b, da, t.x.data(), w1.w, T, A, H, pool);
}

}  // namespace bh07::train
