#include "model/image_preprocess.h"

#include <algorithm>
#include <cmath>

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
void crop_bilinear(const uint8_t *rgb, uint32_t width, uint32_t height, size_t stride,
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

// ---------------------------------------------------------------- Pillow's bicubic resampling

constexpr int kPrecisionBits = 32 - 8 - 2;  // Pillow's fixed point for 8-bit images

double bicubic(double x) {  // a = -0.5
    const double a = -0.5;
    if (x < 0.0) x = -x;
    if (x < 1.0) return ((a + 2.0) * x - (a + 3.0)) * x * x + 1;
    if (x < 2.0) return (((x - 5) * x + 8) * x - 4) * a;
    return 0.0;
}

int taps_for(double scale) {
    const double filterscale = scale < 1.0 ? 1.0 : scale;
    return int(std::ceil(2.0 * filterscale)) * 2 + 1;
}

// Output index `out` of a resize in_size -> out_size: first source index and tap count, and the
// fixed-point weights (Pillow's precompute_coeffs + normalize_coeffs_8bpc, for one index).
int coefficients(int out, int in_size, int out_size, double *taps, int32_t *weights, int *first) {
    const double scale = double(float(in_size)) / out_size;
    const double filterscale = scale < 1.0 ? 1.0 : scale;
    const double support = 2.0 * filterscale, ss = 1.0 / filterscale;
    const double center = (out + 0.5) * scale;
    int xmin = int(center - support + 0.5);
    if (xmin < 0) xmin = 0;
    int xmax = int(center + support + 0.5);
    if (xmax > in_size) xmax = in_size;
    xmax -= xmin;
    double ww = 0.0;
    for (int x = 0; x < xmax; ++x) {
        taps[x] = bicubic((x + xmin - center + 0.5) * ss);
        ww += taps[x];
    }
    for (int x = 0; x < xmax; ++x) {
        const double k = ww != 0.0 ? taps[x] / ww : taps[x];
        weights[x] = k < 0 ? int32_t(-0.5 + k * (1 << kPrecisionBits))
                           : int32_t(0.5 + k * (1 << kPrecisionBits));
    }
    *first = xmin;
    return xmax;
}

uint8_t clip8(int32_t v) {
    const int32_t q = v >> kPrecisionBits;  // arithmetic shift: floor, as Pillow's lookup
    return uint8_t(q < 0 ? 0 : q > 255 ? 255 : q);
}

// Python's round() of d / 2 for d >= 0: halves go to the even neighbour.
int half_round_even(int d) {
    const int q = d / 2;
    return (d % 2 == 0 || q % 2 == 0) ? q : q + 1;
}

void shorter_bicubic_crop(const uint8_t *rgb, uint32_t width, uint32_t height, size_t stride,
                          const VitParams &vp, ResizeScratch &sc, float *out) {
    const int S = int(vp.image_size), W = int(width), H = int(height);
    const int shorter = std::min(W, H), longer = std::max(W, H);
    const int resized_long = int(int64_t(S) * longer / shorter);
    const int new_w = W <= H ? S : resized_long, new_h = W <= H ? resized_long : S;
    const int left = half_round_even(new_w - S), top = half_round_even(new_h - S);
    const bool horizontal = new_w != W, vertical = new_h != H;
    if (horizontal)
        for (int x = 0; x < S; ++x)
            sc.h_bounds[2 * x + 1] =
                coefficients(left + x, W, new_w, sc.taps, sc.h_weights + size_t(x) * sc.max_taps,
                             &sc.h_bounds[2 * x]);
    for (int i = 0; i < sc.max_taps; ++i) sc.row_tag[i] = -1;
    // One source row through the horizontal pass, for the cropped columns only, kept in a ring
    // slot while the windows of the next output rows still use it.
    auto source_row = [&](int y) -> const uint8_t * {
        const uint8_t *src = rgb + size_t(y) * stride;
        if (!horizontal) return src + size_t(left) * 3;
        const int slot = y % sc.max_taps;
        uint8_t *dst = sc.rows + size_t(slot) * 3 * S;
        if (sc.row_tag[slot] == y) return dst;
        sc.row_tag[slot] = y;
        for (int x = 0; x < S; ++x) {
            const int first = sc.h_bounds[2 * x], n = sc.h_bounds[2 * x + 1];
            const int32_t *k = sc.h_weights + size_t(x) * sc.max_taps;
            int32_t s0 = 1 << (kPrecisionBits - 1), s1 = s0, s2 = s0;
            for (int t = 0; t < n; ++t) {
                const uint8_t *p = src + size_t(first + t) * 3;
                s0 += p[0] * k[t];
                s1 += p[1] * k[t];
                s2 += p[2] * k[t];
            }
            dst[3 * x] = clip8(s0);
            dst[3 * x + 1] = clip8(s1);
            dst[3 * x + 2] = clip8(s2);
        }
        return dst;
    };
    const size_t plane = size_t(S) * S;
    for (int oy = 0; oy < S; ++oy) {
        const uint8_t *px = nullptr;
        if (!vertical) {
            px = source_row(top + oy);
        } else {
            int first = 0;
            const int n = coefficients(top + oy, H, new_h, sc.taps, sc.v_weights, &first);
            for (int i = 0; i < 3 * S; ++i) sc.acc[i] = 1 << (kPrecisionBits - 1);
            for (int t = 0; t < n; ++t) {
                const uint8_t *r = source_row(first + t);
                const int32_t k = sc.v_weights[t];
                for (int i = 0; i < 3 * S; ++i) sc.acc[i] += r[i] * k;
            }
            for (int i = 0; i < 3 * S; ++i) sc.row[i] = clip8(sc.acc[i]);
            px = sc.row;
        }
        for (int x = 0; x < S; ++x)
            for (int c = 0; c < 3; ++c)
                out[c * plane + size_t(oy) * S + x] =
                    (float(px[3 * x + c]) / 255.0f - vp.mean[c]) / vp.std[c];
    }
}

}  // namespace

void ResizeScratch::plan(Arena &arena, const VitParams &vp) {
    if (vp.resize != ImageResize::kShorterBicubicCrop) return;
    const int S = int(vp.image_size);
    // The largest downscale any frame can ask: BH07_MAX_IMAGE_SIDE to S in either axis.
    max_taps = taps_for(double(BH07_MAX_IMAGE_SIDE) / S);
    h_weights = arena.take<int32_t>(size_t(S) * max_taps);
    h_bounds = arena.take<int32_t>(size_t(S) * 2);
    v_weights = arena.take<int32_t>(size_t(max_taps));
    taps = arena.take<double>(size_t(max_taps));
    rows = arena.take<uint8_t>(size_t(max_taps) * S * 3);
    row_tag = arena.take<int32_t>(size_t(max_taps));
    row = arena.take<uint8_t>(size_t(S) * 3);
    acc = arena.take<int32_t>(size_t(S) * 3);
}

void preprocess_image(const uint8_t *rgb, uint32_t width, uint32_t height, size_t stride,
                      const VitParams &vp, ResizeScratch &scratch, float *out) {
    if (vp.resize == ImageResize::kShorterBicubicCrop)
        shorter_bicubic_crop(rgb, width, height, stride, vp, scratch, out);
    else
        crop_bilinear(rgb, width, height, stride, vp, out);
}

}  // namespace bh07
