// Camera frame -> model input. Shapes: rgb [height, stride] bytes (interleaved RGB8, top row
// first) -> out [3, S, S] float (CHW), S = image_size.
//   1. centre crop to the largest square: side = min(w, h), x0 = (w - side) / 2, y0 = (h - side) /
//   2
//   2. v = byte / 255
//   3. bilinear resize side -> S, half-pixel centres, edge clamped (torch.nn.functional.interpolate
//      mode='bilinear', align_corners=False, antialias=False)
//   4. (v - mean[c]) / std[c]
#pragma once

#include <cstdint>

#include "model/hparams.h"

namespace bh07 {

void preprocess_image(const uint8_t *rgb, int width, int height, int stride, const VitParams &vp,
                      float *out);

}  // namespace bh07
