#include "train/optimizer.h"

#include <cmath>

namespace bh07::train {

double lr_at(const OptimConfig &c, uint64_t k) {
    const double warmup = std::fmin(c.warmup_ratio * double(c.total_steps), double(c.warmup_steps));
    if (double(k) < warmup) return c.lr * double(k) / std::fmax(1.0, warmup);
    const double progress = (double(k) - warmup) / std::fmax(1.0, double(c.total_steps) - warmup);
    const double r = c.min_lr / c.lr;
    const double f = 0.5 * (1.0 + std::cos(M_PI * 2.0 * 0.5 * progress));
    return c.lr * std::fmax(0.0, f * (1.0 - r) + r);
}

double sum_of_squares(const float *g, size_t n) {
    double ss = 0;
    for (size_t i = 0; i < n; ++i) ss += double(g[i]) * g[i];
    return ss;
}

float clip_factor(double total_norm, double max_norm) {
    const double coef = max_norm / (total_norm + 1e-6);
    return coef < 1.0 ? float(coef) : 1.0f;
}

void adamw_update(float *p, const float *g, float *m, float *v, size_t n, uint64_t t, double lr,
                  const OptimConfig &c, bool decay) {
    const float b1 = float(c.beta1), b2 = float(c.beta2), eps = float(c.eps);
    const double bc1 = 1.0 - std::pow(c.beta1, double(t)), bc2 = 1.0 - std::pow(c.beta2, double(t));
    const float step_size = float(lr / bc1), bc2_sqrt = float(std::sqrt(bc2));
    const float keep = float(1.0 - lr * c.weight_decay), w = 1.0f - b1;
    for (size_t i = 0; i < n; ++i) {
        if (decay) p[i] *= keep;
        m[i] += w * (g[i] - m[i]);  // torch's lerp for a weight below 0.5
        v[i] = v[i] * b2 + (1.0f - b2) * g[i] * g[i];
        p[i] -= step_size * (m[i] / (std::sqrt(v[i]) / bc2_sqrt + eps));
    }
}

}  // namespace bh07::train
