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

struct RankWork {
    Eigen::MatrixXd Y, Yh, G, dG, dYh, dY;
    Eigen::VectorXd r, g;
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig;
    RankWork(int M, int n)
        : Y(M, n), Yh(M, n), G(M, M), dG(M, M), dYh(M, n), dY(M, n), r(M), g(M), eig(M) {}
};

RankWork *rank_work_create(int M, int, int n) {
    return new RankWork(M, n);
}
void rank_work_free(RankWork *w) {
    delete w;
}

// Backward: dR/dlambda_i = (log p_i + 1 - sum_j p_j (log p_j + 1)) / s with s = sum(lambda);
// dG = U diag(dR/dlambda) U^T (a spectral function: valid for repeated eigenvalues too);
// dY^ = 2 dG Y^; dY_r = (dY^_r - Y^_r (Y^_r . dY^_r)) / |Y_r|; dh = dY P^T.
float rank_reg(const float *h, const float *P, int M, int D, int n, float weight, float *dh,
               RankWork *w) {
    for (int r = 0; r < M; ++r)
        for (int j = 0; j < n; ++j) {
            double acc = 0;
            for (int i = 0; i < D; ++i) acc += double(h[size_t(r) * D + i]) * P[size_t(i) * n + j];
            w->Y(r, j) = acc;
        }
    for (int r = 0; r < M; ++r) {
        w->r(r) = w->Y.row(r).norm();
        w->Yh.row(r) = w->Y.row(r) / (w->r(r) > 0 ? w->r(r) : 1.0);
    }
    w->G.noalias() = w->Yh * w->Yh.transpose();
    w->eig.compute(w->G);
    // With more rows than projected dimensions, M - n eigenvalues are zero up to rounding: they
    // add nothing to R (p log p -> 0) and their eigenvectors are orthogonal to every row, so they
    // are dropped below 1e-12 of the trace rather than fed to log().
    const Eigen::VectorXd &lam = w->eig.eigenvalues();
    const double trace = w->G.trace();
    auto live = [&](int i) { return lam(i) > 1e-12 * trace; };
    double s = 0;
    for (int i = 0; i < M; ++i) s += live(i) ? lam(i) : 0.0;
    double R = 0, mean_term = 0;
    Eigen::VectorXd &g = w->g;
    for (int i = 0; i < M; ++i) {
        const double p = live(i) ? lam(i) / s : 0.0;
        const double lp = live(i) ? std::log(p) : 0.0;
        R += p * lp;
        g(i) = live(i) ? lp + 1.0 : 0.0;
        mean_term += p * g(i);
    }
    if (dh) {
        for (int i = 0; i < M; ++i) g(i) = live(i) ? (g(i) - mean_term) / s : 0.0;
        const Eigen::MatrixXd &U = w->eig.eigenvectors();
        w->dG.noalias() = U * g.asDiagonal() * U.transpose();
        w->dYh.noalias() = 2.0 * w->dG * w->Yh;
        for (int r = 0; r < M; ++r) {
            const double dot = w->Yh.row(r).dot(w->dYh.row(r));
            w->dY.row(r) = (w->dYh.row(r) - w->Yh.row(r) * dot) / (w->r(r) > 0 ? w->r(r) : 1.0);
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
