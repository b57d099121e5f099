// AdamW with the official Being-H schedule and clipping (BeingH/train/train.py): torch.optim.AdamW
// element for element, transformers' get_cosine_with_min_lr_schedule_with_warmup, and
// torch.nn.utils.clip_grad_norm_.
//
//   lr(k)   = base * k / W                                  k < W  (k optimiser steps done)
//           = base * (r + (1 - r) * 0.5 * (1 + cos(pi * (k - W) / (S - W))))   after,
//             r = min_lr / base, W = min(warmup_ratio * S, warmup_steps)
//   clip    : total = ||all gradients||_2; if max_norm / (total + 1e-6) < 1 every gradient is
//             scaled by it
//   step t  : p *= 1 - lr * wd (only tensors of >= 2 dimensions: the rule; the official
//             code decays every tensor); m += (1 - b1)(g - m); v = b2 v + (1 - b2) g^2;
//             p -= lr / (1 - b1^t) * m / (sqrt(v) / sqrt(1 - b2^t) + eps)
#pragma once

#include <cstddef>
#include <cstdint>

namespace bh07::train {

struct OptimConfig {
    double lr = 1e-4, beta1 = 0.9, beta2 = 0.999, eps = 1e-8, weight_decay = 1e-5;
    double max_grad_norm = 1.0, min_lr = 1e-7, warmup_ratio = 0.05;
    uint64_t warmup_steps = 2000, total_steps = 1;
};

// The learning rate of optimiser step k (k steps already done).
double lr_at(const OptimConfig &c, uint64_t k);

// Sum of squares of n values, accumulated in double (the global norm adds these per chunk in a
// fixed order: train/trainer.cpp).
double sum_of_squares(const float *g, size_t n);
// The factor clip_grad_norm_ applies (1 when the norm is within max_norm).
float clip_factor(double total_norm, double max_norm);

// One AdamW step t (1-based) on one tensor; decay: whether weight decay applies to it.
void adamw_update(float *p, const float *g, float *m, float *v, size_t n, uint64_t t, double lr,
                  const OptimConfig &c, bool decay);

}  // namespace bh07::train
