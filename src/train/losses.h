// The trainer's loss terms (the paper's method, DESIGN.md "Losses"), each with its gradient.
// Every function returns its value and ADDS weight * d(value)/d(input) to the gradient arrays
// given (nullptr: that side gets no gradient, e.g. a stop-gradient).
//
//   L_FM    = sum(m * (v - u)^2) / (sum(m) + 1e-8)       v predicted velocity, u = a - eps its
//             target, m the action mask (times the RTC post-prefix mask), all [rows, A]; the
//             official Being-H0.5 reduction
//   L_align = mean((p - q)^2)                             p, q the prior / posterior hidden
//             states at the latent positions of one layer, [K, Hu]
//   R_norm  = mean over rows of ReLU(tau - ||h_r||_2)^2   h [M, Hu] latent states
//   R_rank  = sum_i p_i log p_i, p = lambda / sum(lambda), lambda the eigenvalues of G = Y^ Y^T,
//             Y^ the rows of Y = h P normalised, P [Hu, n] a random projection; h [M, Hu]
#pragma once

#include <cstddef>

namespace bh07::train {

float flow_loss(const float *v, const float *u, const float *m, size_t n, float weight, float *dv);

float align_loss(const float *p, const float *q, size_t n, float weight, float *dp, float *dq);

float norm_reg(const float *h, int M, int D, float tau, float weight, float *dh);

// Work space for rank_reg of up to M rows projected to n dimensions (sized once, so a step
// allocates nothing); rank_work_bytes: what it holds.
constexpr int kMaxRankDim = 64;  // R_rank's projection width n: 1 .. this
struct RankWork;
RankWork *rank_work_create(int M, int D, int n);
void rank_work_free(RankWork *w);
size_t rank_work_bytes(int M, int n);
float rank_reg(const float *h, const float *P, int M, int D, int n, float weight, float *dh,
               RankWork *w);

}  // namespace bh07::train
