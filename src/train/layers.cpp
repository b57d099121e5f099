#include "train/layers.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <cstring>

#include "core/thread_pool.h"

namespace bh07::train {

namespace {
constexpr int kRowsPerTask = 4;
int tasks_for(int rows) {
    return (rows + kRowsPerTask - 1) / kRowsPerTask;
}
// Rows [r0, r1) of task t.
void task_rows(int t, int rows, int *r0, int *r1) {
    *r0 = t * kRowsPerTask;
    *r1 = *r0 + kRowsPerTask < rows ? *r0 + kRowsPerTask : rows;
}
}  // namespace

// ---------------------------------------------------------------------------------- linear
// The products go through Eigen's GEMM (single-threaded inside) on fixed blocks of rows or
// weight rows, one block per task: a block's result depends only on its inputs, so the pool's
// size cannot change a bit.

namespace {
using RowMat = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using ConstMap = Eigen::Map<const RowMat>;
using MutMap = Eigen::Map<RowMat>;
constexpr int kGemmBlock = 32;  // rows per task
int gemm_tasks(int rows) {
    return (rows + kGemmBlock - 1) / kGemmBlock;
}
}  // namespace

void linear_forward(float *y, const float *x, const float *W, const float *b, int M, int K, int N,
                    ThreadPool &pool) {
    const ConstMap w(W, N, K);
    pool.parallel_for(gemm_tasks(M), [&](int t, int) {
        const int r0 = t * kGemmBlock, rows = std::min(kGemmBlock, M - r0);
        MutMap out(y + size_t(r0) * N, rows, N);
        out.noalias() = ConstMap(x + size_t(r0) * K, rows, K) * w.transpose();
        if (b)
            for (int r = 0; r < rows; ++r)
                for (int n = 0; n < N; ++n) out(r, n) += b[n];
    });
}

void linear_backward(float *dx, float *dW, float *db, const float *dy, const float *x,
                     const float *W, int M, int K, int N, ThreadPool &pool) {
    const ConstMap w(W, N, K), g(dy, M, N), in(x, M, K);
    if (dx)  // dx = dy W
        pool.parallel_for(gemm_tasks(M), [&](int t, int) {
            const int r0 = t * kGemmBlock, rows = std::min(kGemmBlock, M - r0);
            MutMap(dx + size_t(r0) * K, rows, K).noalias() =
                ConstMap(dy + size_t(r0) * N, rows, N) * w;
        });
    if (dW || db)  // dW += dy^T x, db += column sums of dy, by blocks of weight rows
        pool.parallel_for(gemm_tasks(N), [&](int t, int) {
            const int n0 = t * kGemmBlock, cols = std::min(kGemmBlock, N - n0);
            if (dW)
                MutMap(dW + size_t(n0) * K, cols, K).noalias() +=
                    g.middleCols(n0, cols).transpose() * in;
            if (db)
                for (int n = n0; n < n0 + cols; ++n) {
                    float sum = 0.0f;
                    for (int m = 0; m < M; ++m) sum += dy[size_t(m) * N + n];
                    db[n] += sum;
                }
        });
}

// ---------------------------------------------------------------------------------- norms

void rmsnorm_forward(float *y, float *rstd, const float *x, const float *w, int M, int K, float eps,
                     ThreadPool &pool) {
    pool.parallel_for(tasks_for(M), [&](int t, int) {
        int r0, r1;
        task_rows(t, M, &r0, &r1);
        for (int m = r0; m < r1; ++m) {
            const float *xm = x + size_t(m) * K;
            double ss = 0;
            for (int k = 0; k < K; ++k) ss += double(xm[k]) * xm[k];
            const float r = float(1.0 / std::sqrt(ss / K + double(eps)));
            rstd[m] = r;
            float *ym = y + size_t(m) * K;
            for (int k = 0; k < K; ++k) ym[k] = xm[k] * r * w[k];
        }
    });
}

// With g = dy * w and xhat = x * r:  dx = r * (g - xhat * mean(g * xhat));  dw += dy * xhat.
void rmsnorm_backward(float *dx, float *dw, const float *dy, const float *x, const float *w,
                      const float *rstd, int M, int K, ThreadPool &pool) {
    pool.parallel_for(tasks_for(M), [&](int t, int) {
        int r0, r1;
        task_rows(t, M, &r0, &r1);
        for (int m = r0; m < r1; ++m) {
            const float *xm = x + size_t(m) * K, *dym = dy + size_t(m) * K;
            const float r = rstd[m];
            double dot = 0;
            for (int k = 0; k < K; ++k) dot += double(dym[k]) * w[k] * xm[k] * r;
            const float c = float(dot / K);
            float *dxm = dx + size_t(m) * K;
            for (int k = 0; k < K; ++k) dxm[k] = r * (dym[k] * w[k] - xm[k] * r * c);
        }
    });
    if (dw)  // over columns, rows in order
        for (int m = 0; m < M; ++m) {
            const float *xm = x + size_t(m) * K, *dym = dy + size_t(m) * K;
            const float r = rstd[m];
            for (int k = 0; k < K; ++k) dw[k] += dym[k] * xm[k] * r;
        }
}

void layernorm_forward(float *y, float *mean, float *rstd, const float *x, const float *w,
                       const float *b, int M, int K, float eps, ThreadPool &pool) {
    pool.parallel_for(tasks_for(M), [&](int t, int) {
        int r0, r1;
        task_rows(t, M, &r0, &r1);
        for (int m = r0; m < r1; ++m) {
            const float *xm = x + size_t(m) * K;
            double mu = 0, var = 0;
            for (int k = 0; k < K; ++k) mu += xm[k];
            mu /= K;
            for (int k = 0; k < K; ++k) var += (xm[k] - mu) * (xm[k] - mu);
            var /= K;
            const float r = float(1.0 / std::sqrt(var + double(eps))), mf = float(mu);
            mean[m] = mf;
            rstd[m] = r;
            float *ym = y + size_t(m) * K;
            for (int k = 0; k < K; ++k) {
                const float xhat = (xm[k] - mf) * r;
                ym[k] = w ? xhat * w[k] + b[k] : xhat;
            }
        }
    });
}

// With g = dy * w:  dx = r * (g - mean(g) - xhat * mean(g * xhat));  dw += dy * xhat; db += dy.
void layernorm_backward(float *dx, float *dw, float *db, const float *dy, const float *x,
                        const float *w, const float *mean, const float *rstd, int M, int K,
                        ThreadPool &pool) {
    pool.parallel_for(tasks_for(M), [&](int t, int) {
        int r0, r1;
        task_rows(t, M, &r0, &r1);
        for (int m = r0; m < r1; ++m) {
            const float *xm = x + size_t(m) * K, *dym = dy + size_t(m) * K;
            const float r = rstd[m], mu = mean[m];
            double sg = 0, sgx = 0;
            for (int k = 0; k < K; ++k) {
                const double g = double(dym[k]) * (w ? w[k] : 1.0f);
                sg += g;
                sgx += g * ((xm[k] - mu) * r);
            }
            const float mg = float(sg / K), mgx = float(sgx / K);
            float *dxm = dx + size_t(m) * K;
            for (int k = 0; k < K; ++k) {
                const float g = dym[k] * (w ? w[k] : 1.0f), xhat = (xm[k] - mu) * r;
                dxm[k] = r * (g - mg - xhat * mgx);
            }
        }
    });
    for (int m = 0; m < M; ++m) {
        const float *xm = x + size_t(m) * K, *dym = dy + size_t(m) * K;
        for (int k = 0; k < K; ++k) {
            if (dw) dw[k] += dym[k] * ((xm[k] - mean[m]) * rstd[m]);
            if (db) db[k] += dym[k];
        }
    }
}

// ---------------------------------------------------------------------------------- activations

void swiglu_forward(float *h, const float *g, const float *u, size_t n) {
    for (size_t i = 0; i < n; ++i) h[i] = g[i] / (1.0f + std::exp(-g[i])) * u[i];
}

// silu'(g) = s (1 + g (1 - s)) with s = sigmoid(g)
void swiglu_backward(float *dg, float *du, const float *dh, const float *g, const float *u,
                     size_t n) {
    for (size_t i = 0; i < n; ++i) {
        const float s = 1.0f / (1.0f + std::exp(-g[i]));
        du[i] = dh[i] * g[i] * s;
        dg[i] = dh[i] * u[i] * s * (1.0f + g[i] * (1.0f - s));
    }
}

void gelu_forward(float *y, const float *x, size_t n) {
    for (size_t i = 0; i < n; ++i) y[i] = 0.5f * x[i] * (1.0f + std::erf(x[i] * 0.70710678118f));
}

// gelu'(x) = Phi(x) + x phi(x)
void gelu_backward(float *dx, const float *dy, const float *x, size_t n) {
    for (size_t i = 0; i < n; ++i) {
        const float cdf = 0.5f * (1.0f + std::erf(x[i] * 0.70710678118f));
        const float pdf = 0.39894228040f * std::exp(-0.5f * x[i] * x[i]);
        dx[i] = dy[i] * (cdf + x[i] * pdf);
    }
}

// ---------------------------------------------------------------------------------- RoPE

namespace {
// Rotates each head's halves by the position's angle times `sign`: y1 = x1 c - x2 s',
// y2 = x2 c + x1 s' with s' = sign * s. The backward is the rotation by minus the angle (the
// transpose of an orthogonal map).
void rotate(float *x, const int32_t *pos, const float *cos, const float *sin, int S, int heads,
            int D, float sign) {
    const int half = D / 2;
    for (int t = 0; t < S; ++t) {
        const float *c = cos + size_t(pos[t]) * half, *s = sin + size_t(pos[t]) * half;
        for (int h = 0; h < heads; ++h) {
            float *v = x + (size_t(t) * heads + h) * D;
            for (int i = 0; i < half; ++i) {
                const float a = v[i], b = v[half + i], si = sign * s[i];
                v[i] = a * c[i] - b * si;
                v[half + i] = b * c[i] + a * si;
            }
        }
    }
}
}  // namespace

void rope_forward(float *x, const int32_t *pos, const float *cos, const float *sin, int S,
                  int heads, int D) {
    rotate(x, pos, cos, sin, S, heads, D, 1.0f);
}

void rope_backward(float *dx, const int32_t *pos, const float *cos, const float *sin, int S,
                   int heads, int D) {
    rotate(dx, pos, cos, sin, S, heads, D, -1.0f);
}

// ---------------------------------------------------------------------------------- attention
// Per head, as matrices (Eigen's GEMM; a head's columns of the row-major q/k/v are a strided
// block):  S = q_h k_g^T / sqrt(D) (masked: -inf), P = softmax(S) row-wise, out_h = P v_g.
// One task per head writes that head's output and probabilities, so threads cannot change a bit.

void attention_forward(float *out, float *probs, const float *q, const float *k, const float *v,
                       const uint8_t *mask, int Sq, int Sk, int H, int Hk, int D,
                       ThreadPool &pool) {
    const int group = H / Hk;
    const float scale = 1.0f / std::sqrt(float(D));
    const ConstMap Q(q, Sq, H * D), Kt(k, Sk, Hk * D), V(v, Sk, Hk * D);
    pool.parallel_for(H, [&](int h, int) {
        const int g = h / group;
        MutMap P(probs + size_t(h) * Sq * Sk, Sq, Sk);
        P.noalias() = (Q.middleCols(h * D, D) * Kt.middleCols(g * D, D).transpose()) * scale;
        for (int i = 0; i < Sq; ++i) {
            float *p = &P(i, 0);
            const uint8_t *m = mask + size_t(i) * Sk;
            float mx = -INFINITY;
            for (int j = 0; j < Sk; ++j)
                if (m[j] && p[j] > mx) mx = p[j];
            double sum = 0;
            for (int j = 0; j < Sk; ++j) {
                p[j] = m[j] ? std::exp(p[j] - mx) : 0.0f;
                sum += p[j];
            }
            const float inv = float(1.0 / sum);
            for (int j = 0; j < Sk; ++j) p[j] *= inv;
        }
        Eigen::Map<RowMat, 0, Eigen::OuterStride<>> O(out + size_t(h) * D, Sq, D,
                                                      Eigen::OuterStride<>(H * D));
        O.noalias() = P * V.middleCols(g * D, D);
    });
}

// dP = dout_h v_g^T;  dS = P o (dP - rowsum(P o dP)) / sqrt(D);  dq_h = dS k_g;
// dk_g += dS^T q_h;  dv_g += P^T dout_h. One task per K/V head (its query heads in order) owns
// dk_g, dv_g and those heads' dq.
void attention_backward(float *dq, float *dk, float *dv, const float *dout, const float *probs,
                        const float *q, const float *k, const float *v, int Sq, int Sk, int H,
                        int Hk, int D, ThreadPool &pool) {
    const int group = H / Hk;
    const float scale = 1.0f / std::sqrt(float(D));
    const ConstMap Q(q, Sq, H * D), Kt(k, Sk, Hk * D), V(v, Sk, Hk * D), dO(dout, Sq, H * D);
    using Strided = Eigen::Map<RowMat, 0, Eigen::OuterStride<>>;
    pool.parallel_for(Hk, [&](int g, int) {
        Strided dK(dk + size_t(g) * D, Sk, D, Eigen::OuterStride<>(Hk * D));
        Strided dV(dv + size_t(g) * D, Sk, D, Eigen::OuterStride<>(Hk * D));
        dK.setZero();
        dV.setZero();
        RowMat dS(Sq, Sk);
        for (int h = g * group; h < (g + 1) * group; ++h) {
            const ConstMap P(probs + size_t(h) * Sq * Sk, Sq, Sk);
            dS.noalias() = dO.middleCols(h * D, D) * V.middleCols(g * D, D).transpose();
            for (int i = 0; i < Sq; ++i) {
                double pdp = 0;
                for (int j = 0; j < Sk; ++j) pdp += double(P(i, j)) * dS(i, j);
                for (int j = 0; j < Sk; ++j) dS(i, j) = P(i, j) * (dS(i, j) - float(pdp)) * scale;
            }
            Strided(dq + size_t(h) * D, Sq, D, Eigen::OuterStride<>(H * D)).noalias() =
                dS * Kt.middleCols(g * D, D);
            dK.noalias() += dS.transpose() * Q.middleCols(h * D, D);
            dV.noalias() += P.transpose() * dO.middleCols(h * D, D);
        }
    });
}

}  // namespace bh07::train
