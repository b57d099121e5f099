#include "train/layers.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <utility>

#include "core/thread_pool.h"
#include "train/gemm.h"

namespace bh07::train {

namespace {
// Runs f(task, thread) for every task: on the pool, or on the calling thread when the whole job
// is too small to pay for waking the workers (a small model's layers). Every task owns its
// outputs either way, so the bits are the same.
constexpr double kInlineFlops = 2e5;
template <class F>
void run_tasks(ThreadPool &pool, int n, double flops, F &&f) {
    if (flops < kInlineFlops) {
        for (int t = 0; t < n; ++t) f(t, 0);
        return;
    }
    pool.parallel_for(n, std::forward<F>(f));
}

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
// The products go through the trainer's GEMM (train/gemm.h) on fixed blocks of 256 output
// columns or weight rows, one block per task: a block's result depends only on its inputs, so the
// pool's size cannot change a bit.

namespace {
constexpr int kGemmBlock = 256;  // columns (or weight rows) per task
int gemm_tasks(int n) {
    return (n + kGemmBlock - 1) / kGemmBlock;
}
}  // namespace

void linear_forward(float *y, const float *x, const float *W, const float *b, int M, int K, int N,
                    ThreadPool &pool) {
    const double flops = 2.0 * M * K * N;
    run_tasks(pool, gemm_tasks(N), flops, [&](int t, int) {  // y[:, n0..] = x W[n0..]^T
        const int n0 = t * kGemmBlock, cols = std::min(kGemmBlock, N - n0);
        gemm({y + n0, N, x, K, false, W + size_t(n0) * K, K, true, M, cols, K, 1.0f, false});
        if (b)
            for (int r = 0; r < M; ++r)
                for (int n = 0; n < cols; ++n) y[size_t(r) * N + n0 + n] += b[n0 + n];
    });
}

void linear_backward(float *dx, float *dW, float *db, const float *dy, const float *x,
                     const float *W, int M, int K, int N, ThreadPool &pool) {
    if (dx)  // dx[:, k0..] = dy W[:, k0..]
        run_tasks(pool, gemm_tasks(K), 2.0 * M * K * N, [&](int t, int) {
            const int k0 = t * kGemmBlock, cols = std::min(kGemmBlock, K - k0);
            gemm({dx + k0, K, dy, N, false, W + k0, K, false, M, cols, N, 1.0f, false});
        });
    if (dW || db)  // dW[n0..] += dy[:, n0..]^T x, db += column sums of dy
        run_tasks(pool, gemm_tasks(N), 2.0 * M * K * N, [&](int t, int) {
            const int n0 = t * kGemmBlock, cols = std::min(kGemmBlock, N - n0);
            if (dW)
                gemm({dW + size_t(n0) * K, K, dy + n0, N, true, x, K, false, cols, K, M, 1.0f,
                      true});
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
    run_tasks(pool, tasks_for(M), 8.0 * M * K, [&](int t, int) {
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
    run_tasks(pool, tasks_for(M), 8.0 * M * K, [&](int t, int) {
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
    run_tasks(pool, tasks_for(M), 8.0 * M * K, [&](int t, int) {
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
    run_tasks(pool, tasks_for(M), 8.0 * M * K, [&](int t, int) {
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
// Per head and block, as matrices (the trainer's GEMM; a head's columns of the row-major q/k/v
// are a strided block):  S = q_h k_g^T / sqrt(D) (masked: -inf), P = softmax(S) row-wise,
// out_h = P v_g. One task per head writes that head's output and probabilities, so threads
// cannot change a bit.

namespace {
// Block b's query rows [*q0, *q1) and keys [*k0, *k1).
void block_range(const AttnBlocks &bl, int b, int Sq, int Sk, int *q0, int *q1, int *k0, int *k1) {
    *q0 = bl.q ? bl.q[b] : 0, *q1 = bl.q ? bl.q[b + 1] : Sq;
    *k0 = bl.k ? bl.k[b] : 0, *k1 = bl.k ? bl.k[b + 1] : Sk;
}
}  // namespace

size_t attention_block_area(const AttnBlocks &bl, int Sq, int Sk) {
    size_t area = 0;
    for (int b = 0; b < bl.n; ++b) {
        int q0, q1, k0, k1;
        block_range(bl, b, Sq, Sk, &q0, &q1, &k0, &k1);
        area += size_t(q1 - q0) * size_t(k1 - k0);
    }
    return area;
}

size_t attention_max_block_area(const AttnBlocks &bl, int Sq, int Sk) {
    size_t area = 0;
    for (int b = 0; b < bl.n; ++b) {
        int q0, q1, k0, k1;
        block_range(bl, b, Sq, Sk, &q0, &q1, &k0, &k1);
        area = std::max(area, size_t(q1 - q0) * size_t(k1 - k0));
    }
    return area;
}

void attention_forward(float *out, float *probs, const float *q, const float *k, const float *v,
                       const uint8_t *mask, int Sq, int Sk, int H, int Hk, int D,
                       const AttnBlocks &bl, ThreadPool &pool) {
    const int group = H / Hk, qs = H * D, ks = Hk * D;
    const float scale = 1.0f / std::sqrt(float(D));
    const size_t area = attention_block_area(bl, Sq, Sk);
    run_tasks(pool, H, 4.0 * H * double(area) * D, [&](int h, int) {
        const int g = h / group;
        size_t off = 0;
        for (int b = 0; b < bl.n; ++b) {
            int q0, q1, k0, k1;
            block_range(bl, b, Sq, Sk, &q0, &q1, &k0, &k1);
            const int nq = q1 - q0, nk = k1 - k0;
            float *P = probs + size_t(h) * area + off;
            const uint8_t *bm = mask ? mask + off : nullptr;
            off += size_t(nq) * nk;
            gemm({P, nk, q + size_t(q0) * qs + h * D, qs, false, k + size_t(k0) * ks + g * D, ks,
                  true, nq, nk, D, scale, false});
            for (int i = 0; i < nq; ++i) {
                float *p = P + size_t(i) * nk;
                const uint8_t *m = bm ? bm + size_t(i) * nk : nullptr;
                float mx = -INFINITY;
                for (int j = 0; j < nk; ++j)
                    if ((!m || m[j]) && p[j] > mx) mx = p[j];
                double sum = 0;
                for (int j = 0; j < nk; ++j) {
                    p[j] = !m || m[j] ? std::exp(p[j] - mx) : 0.0f;
                    sum += p[j];
                }
                const float inv = float(1.0 / sum);
                for (int j = 0; j < nk; ++j) p[j] *= inv;
            }
            gemm({out + size_t(q0) * qs + h * D, qs, P, nk, false, v + size_t(k0) * ks + g * D, ks,
                  false, nq, D, nk, 1.0f, false});
        }
    });
}

// dP = dout_h v_g^T;  dS = P o (dP - rowsum(P o dP)) / sqrt(D);  dq_h = dS k_g;
// dk_g += dS^T q_h;  dv_g += P^T dout_h. One task per K/V head (its query heads in order) owns
// dk_g, dv_g and those heads' dq; dS lives in the task's thread's share of the scratch.
void attention_backward(float *dq, float *dk, float *dv, const float *dout, const float *probs,
                        const float *q, const float *k, const float *v, int Sq, int Sk, int H,
                        int Hk, int D, const AttnBlocks &bl, float *scratch, ThreadPool &pool) {
    const int group = H / Hk, qs = H * D, ks = Hk * D;
    const float scale = 1.0f / std::sqrt(float(D));
    const size_t area = attention_block_area(bl, Sq, Sk);
    const size_t share = attention_max_block_area(bl, Sq, Sk);
    run_tasks(pool, Hk, 8.0 * H * double(area) * D, [&](int g, int thread) {
        for (int j = 0; j < Sk; ++j) {
            std::memset(dk + size_t(j) * ks + g * D, 0, sizeof(float) * size_t(D));
            std::memset(dv + size_t(j) * ks + g * D, 0, sizeof(float) * size_t(D));
        }
        float *dS = scratch + size_t(thread) * share;
        for (int h = g * group; h < (g + 1) * group; ++h) {
            size_t off = 0;
            for (int b = 0; b < bl.n; ++b) {
                int q0, q1, k0, k1;
                block_range(bl, b, Sq, Sk, &q0, &q1, &k0, &k1);
                const int nq = q1 - q0, nk = k1 - k0;
                const float *P = probs + size_t(h) * area + off;
                off += size_t(nq) * nk;
                const float *dout_b = dout + size_t(q0) * qs + h * D;
                const float *q_b = q + size_t(q0) * qs + h * D;
                const float *k_b = k + size_t(k0) * ks + g * D;
                const float *v_b = v + size_t(k0) * ks + g * D;
                gemm({dS, nk, dout_b, qs, false, v_b, ks, true, nq, nk, D, 1.0f, false});
                for (int i = 0; i < nq; ++i) {
                    const float *p = P + size_t(i) * nk;
                    float *d = dS + size_t(i) * nk;
                    double pdp = 0;
                    for (int j = 0; j < nk; ++j) pdp += double(p[j]) * d[j];
                    for (int j = 0; j < nk; ++j) d[j] = p[j] * (d[j] - float(pdp)) * scale;
                }
                gemm({dq + size_t(q0) * qs + h * D, qs, dS, nk, false, k_b, ks, false, nq, D, nk,
                      1.0f, false});
                gemm({dk + size_t(k0) * ks + g * D, ks, dS, nk, true, q_b, qs, false, nk, D, nq,
                      1.0f, true});
                gemm({dv + size_t(k0) * ks + g * D, ks, P, nk, true, dout_b, qs, false, nk, D, nq,
                      1.0f, true});
            }
        }
    });
}

}  // namespace bh07::train
