// V-JEPA's 3-D rotary positions (facts in model/vision.h), for the runtime's ViT and the trainer's.
//
// A clip of g x g patches per time step: token i sits at time i / g^2, height (i mod g^2) / g and
// width i mod g; height and width are scaled by (ref_grid - 1) / (g - 1) when ref_grid > 0. Each
// head's first 3 * r dimensions (r = axis_dims) rotate in three slices — time, height, width — by
// position * theta^(-2j / r) for the adjacent pair (2j, 2j + 1); the rest are left alone.
#pragma once

#include <cstddef>

namespace bh07 {

// Floats of one table (cos or sin) for n tokens: [n, 3, axis_dims / 2].
inline size_t rope3d_table_floats(int n_tokens, int axis_dims) {
    return size_t(n_tokens) * 3 * size_t(axis_dims / 2);
}

// cos/sin of every token's three angles, computed in double and rounded once.
void rope3d_tables(int grid, int n_tokens, int axis_dims, int ref_grid, float theta, float *cos_out,
                   float *sin_out);

// Rotates rows [row_begin, row_end) of x (row r at x + r * stride; `heads` heads of head_dim)
// by the tables' angles; inverse rotates by minus the angles (the backward: the rotation's
// transpose).
void rope3d_rotate(float *x, size_t stride, int row_begin, int row_end, int heads, int head_dim,
                   int axis_dims, const float *cos_t, const float *sin_t, bool inverse);

}  // namespace bh07
