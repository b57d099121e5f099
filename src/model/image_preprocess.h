// Camera frame -> model input. Shapes: rgb [height, stride] bytes (interleaved RGB8, top row
// first) -> out [3, S, S] float (CHW), S = image_size. Two modes, chosen by the model
// (VitParams::resize, metadata "beingh07.vit.image_resize"):
//
// kShorterBicubicCrop ("shorter_bicubic_crop", what the official Being-H policy does with
// torchvision on a PIL image: Resize(S, BICUBIC, antialias) -> CenterCrop(S) -> ToTensor ->
// Normalize), reproduced to the byte:
//   1. the shorter side becomes S, the longer floor(S * long / short) (torchvision's rule)
//   2. PIL's 8-bit bicubic resampling (a = -0.5, support 2 widened by the downscale factor, so
//      antialiased): a horizontal pass rounded to uint8, then a vertical pass rounded to uint8,
//      each with 22-bit fixed-point weights, as Pillow's Resample.c computes them
//   3. centre crop S x S at round-half-even((new - S) / 2) (Python's round) in each axis; only
//      the cropped pixels are computed, one output row at a time, each source row through the
//      horizontal pass once (a ring of max_taps rows: one output row's window always fits)
//   4. v = byte / 255, (v - mean[c]) / std[c]
//
// kCropBilinear ("crop_bilinear", the earlier bh07 mode, kept for models converted with it):
//   1. centre crop to the largest square: side = min(w, h), x0 = (w - side) / 2, y0 = (h - side) /
//   2
//   2. v = byte / 255
//   3. bilinear resize side -> S, half-pixel centres, edge clamped (torch.nn.functional.interpolate
//      mode='bilinear', align_corners=False, antialias=False)
//   4. (v - mean[c]) / std[c]
#pragma once

#include <cstddef>
#include <cstdint>

#include "core/arena.h"
#include "model/hparams.h"

namespace bh07 {

// Memory of the bicubic mode, planned once for the largest frame (BH07_MAX_IMAGE_SIDE a side).
struct ResizeScratch {
    int32_t *h_weights = nullptr;  // [S, max_taps] fixed-point weights of the cropped columns
    int32_t *h_bounds = nullptr;   // [S, 2] first source column, tap count
    int32_t *v_weights = nullptr;  // [max_taps] one output row's weights
    double *taps = nullptr;        // [max_taps] weights before fixed point
    uint8_t *rows = nullptr;       // [max_taps, S, 3] source rows after the horizontal pass
    int32_t *row_tag = nullptr;    // [max_taps] which source row each slot of `rows` holds
    uint8_t *row = nullptr;        // [S, 3] one output row
    int32_t *acc = nullptr;        // [S, 3] one output row's vertical sums
    int max_taps = 0;

    void plan(Arena &arena, const VitParams &vp);  // takes nothing for kCropBilinear
};

// width, height in 1 .. BH07_MAX_IMAGE_SIDE; stride >= 3 * width, the buffer's real row pitch.
void preprocess_image(const uint8_t *rgb, uint32_t width, uint32_t height, size_t stride,
                      const VitParams &vp, ResizeScratch &scratch, float *out);

}  // namespace bh07
