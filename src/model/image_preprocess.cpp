#include "model/image_preprocess.h"

#include <algorithm>

namespace bh07 {

namespace {
// Source taps of one output coordinate, as torch computes them for align_corners=False.
struct Tap {
    int i0, i1;
    float l0, l1;
};
Tap tap(int dst, int in, int out) {
    float scale = float(in) / float(out);
    float src = std::max(scale * (float(dst) + 0.5f) - 0.5f, 0.0f);
    int i0 = int(src);
    i0 = std::min(i0, in - 1);
    int i1 = i0 < in - 1 ? i0 + 1 : i0;
    float l1 = src - float(i0);
    if (l1 > 1.0f) l1 = 1.0f;
    return {i0, i1, 1.0f - l1, l1};
}
}  // namespace

void preprocess_image(const uint8_t *rgb, uint32_t width, uint32_t height, size_t stride,
                      const VitParams &vp, float *out) {
    // Sides are at most BH07_MAX_IMAGE_SIDE (checked by the caller), so they fit an int; every
    // byte offset is formed in size_t from non-negative parts.
    const int side = int(std::min(width, height));
    const int x0 = (int(width) - side) / 2, y0 = (int(height) - side) / 2;
    const int S = int(vp.image_size);
    const size_t plane = size_t(S) * S;
    for (int oy = 0; oy < S; ++oy) {
        Tap ty = tap(oy, side, S);
        const uint8_t *r0 = rgb + size_t(y0 + ty.i0) * stride;
        const uint8_t *r1 = rgb + size_t(y0 + ty.i1) * stride;  // rows < height: inside the buffer
        for (int ox = 0; ox < S; ++ox) {
            Tap tx = tap(ox, side, S);
            const size_t c0 = size_t(x0 + tx.i0) * 3, c1 = size_t(x0 + tx.i1) * 3;
            for (int c = 0; c < 3; ++c) {
                float v00 = r0[c0 + c] / 255.0f, v01 = r0[c1 + c] / 255.0f;
                float v10 = r1[c0 + c] / 255.0f, v11 = r1[c1 + c] / 255.0f;
                float v = ty.l0 * (tx.l0 * v00 + tx.l1 * v01) + ty.l1 * (tx.l0 * v10 + tx.l1 * v11);
                out[c * plane + size_t(oy) * S + ox] = (v - vp.mean[c]) / vp.std[c];
            }
        }
    }
}

}  // namespace bh07
