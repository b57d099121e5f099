#include "core/rope3d.h"

#include <cmath>

namespace bh07 {

void rope3d_tables(int grid, int n_tokens, int axis_dims, int ref_grid, float theta, float *cos_out,
                   float *sin_out) {
    const int half = axis_dims / 2, per_time = grid * grid;
    const double scale = ref_grid > 0 ? double(ref_grid - 1) / double(grid - 1) : 1.0;
    for (int i = 0; i < n_tokens; ++i) {
        const int in_time = i % per_time;
        const double pos[3] = {double(i / per_time), double(in_time / grid) * scale,
                               double(in_time % grid) * scale};
        for (int a = 0; a < 3; ++a)
            for (int j = 0; j < half; ++j) {
                const double angle = pos[a] * std::pow(double(theta), -double(j) / half);
                const size_t at = (size_t(i) * 3 + size_t(a)) * size_t(half) + size_t(j);
                cos_out[at] = float(std::cos(angle));
                sin_out[at] = float(std::sin(angle));
            }
    }
}

void rope3d_rotate(float *x, size_t stride, int row_begin, int row_end, int heads, int head_dim,
                   int axis_dims, const float *cos_t, const float *sin_t, bool inverse) {
    const int half = axis_dims / 2;
    for (int i = row_begin; i < row_end; ++i) {
        const float *c = cos_t + size_t(i) * 3 * size_t(half);
        const float *s = sin_t + size_t(i) * 3 * size_t(half);
        for (int h = 0; h < heads; ++h) {
            float *head = x + size_t(i) * stride + size_t(h) * size_t(head_dim);
            for (int a = 0; a < 3; ++a)
                for (int j = 0; j < half; ++j) {
                    float *pair = head + a * axis_dims + 2 * j;
                    const float x0 = pair[0], x1 = pair[1];
                    const float cj = c[a * half + j],
                                sj = inverse ? -s[a * half + j] : s[a * half + j];
                    pair[0] = x0 * cj - x1 * sj;
                    pair[1] = x1 * cj + x0 * sj;
                }
        }
    }
}

}  // namespace bh07
