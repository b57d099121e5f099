#include "train/losses.h"

#include <Eigen/Dense>
#include <cmath>

namespace bh07::train {

float flow_loss(const float *v, const float *u, const float *m, size_t n, float weight, float *dv) {
    double msum = 0, sq = 0;
    for (size_t i = 0; i < n; ++i) {
        msum += m[i];
        const double d = double(v[i]) - u[i];
        sq += m[i] * d * d;
    }
    const double denom = msum + 1e-8;
    if (dv)
        for (size_t i = 0; i < n; ++i)
            dv[i] += float(weight * 2.0 * m[i] * (double(v[i]) - u[i]) / denom);
    return float(sq / denom);
}

float align_loss(const float *p, const float *q, size_t n, float weight, float *dp, float *dq) {
    double sq = 0;
    for (size_t i = 0; i < n; ++i) {
        const double d = double(p[i]) - q[i];
        sq += d * d;
        const float g = float(weight * 2.0 * d / double(n));
        if (dp) dp[i] += g;
        if (dq) dq[i] -= g;
    }
    return float(sq / double(n));
}

// d/dh_r of ReLU(tau - |h_r|)^2 = -2 ReLU(tau - |h_r|) h_r / |h_r|
float norm_reg(const float *h, int M, int D, float tau, float weight, float *dh) {
    double total = 0;
    for (int r = 0; r < M; ++r) {
        const float *x = h + size_t(r) * D;
        double nn = 0;
        for (int i = 0; i < D; ++i) nn += double(x[i]) * x[i];
        const double norm = std::sqrt(nn), gap = double(tau) - norm;
        if (gap <= 0) continue;
        total += gap * gap;
        if (dh && norm > 0) {
            const double g = weight * -2.0 * gap / norm / M;
            for (int i = 0; i < D; ++i) dh[size_t(r) * D + i] += float(g * x[i]);
        }
    }
    return float(total / M);
}

// The spectrum is taken of the n x n Gram C = Y^T Y^ rather than the M x M G = Y^ Y^T: the two
// share their nonzero eigenvalues (the rest add nothing: p log p -> 0), C's size is fixed by n
// whatever the batch. Its matrices have a compile-time bound (kMaxRankDim) so that they and the
// solver's temporaries live inline: the eigen-decomposition allocates nothing.
using RankMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, kMaxRankDim, kMaxRankDim>;
using RankVec = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kMaxRankDim, 1>;
struct RankWork {
    int max_rows, n;
    Eigen::MatrixXd Y, Yh, dY;  // [max_rows, n]
    RankMat C, dC;              // [n, n]
    Eigen::VectorXd r;
    RankVec g;
    Eigen::SelfAdjointEigenSolver<RankMat> eig;
    RankWork(int M, int n_)
        : max_rows(M),
          n(n_),
          Y(M, n_),
          Yh(M, n_),
          dY(M, n_),
          C(n_, n_),
          dC(n_, n_),
          r(M),
          g(n_),
          eig(n_) {}
};

RankWork *rank_work_create(int M, int, int n) {
    return new RankWork(M, n);
}
void rank_work_free(RankWork *w) {
    delete w;
}
size_t rank_work_bytes(int M, int n) {
    return sizeof(RankWork) + sizeof(double) * (3 * size_t(M) * n + M);
}

// Backward: dR/dlambda_i = (log p_i + 1 - sum_j p_j (log p_j + 1)) / s with s = sum(lambda);
// dC = V diag(dR/dlambda) V^T (a spectral function: valid for repeated eigenvalues too);
// dY^ = 2 Y^ dC; dY_r = (dY^_r - Y^_r (Y^_r . dY^_r)) / |Y_r|; dh = dY P^T.
// Plain loops over the M rows: Eigen's products on dynamic blocks could allocate.
float rank_reg(const float *h, const float *P, int M, int D, int n, float weight, float *dh,
               RankWork *w) {
    for (int r = 0; r < M; ++r) {
        double nn = 0;
        for (int j = 0; j < n; ++j) {
            double acc = 0;
            for (int i = 0; i < D; ++i) acc += double(h[size_t(r) * D + i]) * P[size_t(i) * n + j];
            w->Y(r, j) = acc;
            nn += acc * acc;
        }
        w->r(r) = std::sqrt(nn);
        const double inv = w->r(r) > 0 ? 1.0 / w->r(r) : 1.0;
        for (int j = 0; j < n; ++j) w->Yh(r, j) = w->Y(r, j) * inv;
    }
    for (int a = 0; a < n; ++a)
        for (int b = 0; b < n; ++b) {
            double acc = 0;
            for (int r = 0; r < M; ++r) acc += w->Yh(r, a) * w->Yh(r, b);
            w->C(a, b) = acc;
        }
    w->eig.compute(w->C);
    // With fewer rows than projected dimensions, n - M eigenvalues are zero up to rounding: they
    // add nothing to R (p log p -> 0) and their eigenvectors are orthogonal to every row, so they
    // are dropped below 1e-12 of the trace rather than fed to log().
    const RankVec &lam = w->eig.eigenvalues();
    const double trace = w->C.trace();
    auto live = [&](int i) { return lam(i) > 1e-12 * trace; };
    double s = 0;
    for (int i = 0; i < n; ++i) s += live(i) ? lam(i) : 0.0;
    double R = 0, mean_term = 0;
    RankVec &g = w->g;
    for (int i = 0; i < n; ++i) {
        const double p = live(i) ? lam(i) / s : 0.0;
        const double lp = live(i) ? std::log(p) : 0.0;
        R += p * lp;
        g(i) = live(i) ? lp + 1.0 : 0.0;
        mean_term += p * g(i);
    }
    if (dh) {
        for (int i = 0; i < n; ++i) g(i) = live(i) ? (g(i) - mean_term) / s : 0.0;
        const RankMat &V = w->eig.eigenvectors();
        for (int a = 0; a < n; ++a)
            for (int b = 0; b < n; ++b) {
                double acc = 0;
                for (int i = 0; i < n; ++i) acc += V(a, i) * g(i) * V(b, i);
                w->dC(a, b) = acc;
            }
        for (int r = 0; r < M; ++r) {
            double dot = 0;
            for (int j = 0; j < n; ++j) {
                double acc = 0;
                for (int b = 0; b < n; ++b) acc += w->Yh(r, b) * w->dC(b, j);
                w->dY(r, j) = 2.0 * acc;  // dY^ for now
                dot += w->Yh(r, j) * w->dY(r, j);
            }
            const double inv = w->r(r) > 0 ? 1.0 / w->r(r) : 1.0;
            for (int j = 0; j < n; ++j) w->dY(r, j) = (w->dY(r, j) - w->Yh(r, j) * dot) * inv;
        }
        for (int r = 0; r < M; ++r)
            for (int i = 0; i < D; ++i) {
                double acc = 0;
                for (int j = 0; j < n; ++j) acc += w->dY(r, j) * P[size_t(i) * n + j];
                dh[size_t(r) * D + i] += float(weight * acc);
            }
    }
    return float(R);
}

}  // namespace bh07::train
