// Camera frame -> model input. Shapes: rgb [height, stride] bytes (interleaved RGB8, top row
// first) -> out [3, S, S] float (CHW), S = image_size.
//   1. centre crop to the largest square: side = min(w, h), x0 = (w - side) / 2, y0 = (h - side) /
//   2
//   2. v = byte / 255
//   3. bilinear resize side -> S, half-pixel centres, edge clamped (torch.nn.functional.interpolate
//      mode='bilinear', align_corners=False, antialias=False)
//   4. (v - mean[c]) / std[c]
#pragma once

#include <cstddef>
#include <cstdint>

#include "model/hparams.h"

namespace bh07 {

// width, height in 1 .. BH07_MAX_IMAGE_SIDE; stride >= 3 * width, the buffer's real row pitch.
void preprocess_image(const uint8_t *rgb, uint32_t width, uint32_t height, size_t stride,
                      const VitParams &vp, float *out);

}  // namespace bh07
