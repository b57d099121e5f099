#include "core/ops.h"

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <unsupported/Eigen/SpecialFunctions>

#include "core/gemm.h"
#include "core/thread_pool.h"

namespace bh07 {

namespace {
constexpr int kRowsPerTask = 8;
int row_tasks(int rows) {
    return (rows + kRowsPerTask - 1) / kRowsPerTask;
}
}  // namespace

namespace {
// The sum over i < n of term(x[i]) in double: eight partial sums (i mod 8) added in a fixed tree,
// then the tail. One chain of double adds ran at an add's latency per value (the norms were 2.5 %
// of a denoising step); eight chains run at the adder's rate, and the compiler may vectorise them.
// The order depends on n alone, never on where the row lies or on the threads.
template <class Term>
double sum8(const float *x, int n, Term term) {
    double s[8] = {};
    int i = 0;
    for (; i + 8 <= n; i += 8)
        for (int l = 0; l < 8; ++l) s[l] += term(x[i + l]);
    double r = ((s[0] + s[1]) + (s[2] + s[3])) + ((s[4] + s[5]) + (s[6] + s[7]));
    for (; i < n; ++i) r += term(x[i]);
    return r;
}
}  // namespace

void layer_norm(float *y, const float *x, const float *w, const float *b, int rows, int dim,
                float eps, ThreadPool &pool) {
    pool.parallel_for(row_tasks(rows), [&](int t, int) {
        for (int r = t * kRowsPerTask; r < rows && r < (t + 1) * kRowsPerTask; ++r) {
            const float *xr = x + size_t(r) * dim;
            float *yr = y + size_t(r) * dim;
            const double mean = sum8(xr, dim, [](float v) { return double(v); }) / dim;
            const double var = sum8(xr, dim,
                                    [mean](float v) {
                                        const double d = v - mean;
                                        return d * d;
                                    }) /
                               dim;
            float inv = float(1.0 / std::sqrt(var + double(eps)));
            float m = float(mean);
            if (w)
                for (int i = 0; i < dim; ++i) yr[i] = (xr[i] - m) * inv * w[i] + b[i];
            else
                for (int i = 0; i < dim; ++i) yr[i] = (xr[i] - m) * inv;
        }
    });
}

void rms_norm_row(float *y, const float *x, const float *w, int dim, float eps) {
    const double ss = sum8(x, dim, [](float v) { return double(v) * v; });
    const float inv = float(1.0 / std::sqrt(ss / dim + double(eps)));
    for (int i = 0; i < dim; ++i) y[i] = x[i] * inv * w[i];
}

void rms_norm(float *y, const float *x, const float *w, int rows, int dim, float eps,
              ThreadPool &pool) {
    pool.parallel_for(row_tasks(rows), [&](int t, int) {
        for (int r = t * kRowsPerTask; r < rows && r < (t + 1) * kRowsPerTask; ++r)
            rms_norm_row(y + size_t(r) * dim, x + size_t(r) * dim, w, dim, eps);
    });
}

void add_rms_norm(float *x, float *y, const float *w, int rows, int dim, float eps,
                  ThreadPool &pool) {
    pool.parallel_for(row_tasks(rows), [&](int t, int) {
        for (int r = t * kRowsPerTask; r < rows && r < (t + 1) * kRowsPerTask; ++r) {
            float *xr = x + size_t(r) * dim, *yr = y + size_t(r) * dim;
            add_inplace(xr, yr, size_t(dim));
            rms_norm_row(yr, xr, w, dim, eps);
        }
    });
}

// Element-wise kernels are Eigen array expressions over arena memory: one vectorised pass each.
namespace {
using Arr = Eigen::Map<Eigen::ArrayXf>;
using ConstArr = Eigen::Map<const Eigen::ArrayXf>;
Eigen::Index idx(size_t n) {
    return Eigen::Index(n);
}
}  // namespace

namespace {
// Calls fn(begin, count) over [0, n) in chunks of kChunk.
template <class F>
void over_chunks(size_t n, ThreadPool &pool, F &&fn) {
    constexpr size_t kChunk = 16384;
    const int chunks = int((n + kChunk - 1) / kChunk);
    pool.parallel_for(chunks, [&](int c, int) {
        const size_t b = size_t(c) * kChunk;
        fn(b, std::min(kChunk, n - b));
    });
}
}  // namespace

// Exact GELU with Eigen's vectorised erf (a rational fit, within a couple of ulp on [-4, 4] and
// +-1 beyond). std::erf one element at a time was about a sixth of a ViT frame.
void gelu_inplace(float *x, size_t n, ThreadPool &pool) {
    over_chunks(n, pool, [&](size_t b, size_t c) {
        Arr a(x + b, idx(c));
        a = 0.5f * a * (1.0f + (a * 0.70710678118654752f).erf());
    });
}
void silu_inplace(float *x, size_t n, ThreadPool &pool) {
    over_chunks(n, pool, [&](size_t b, size_t c) {
        Arr a(x + b, idx(c));
        a = a / (1.0f + (-a).exp());
    });
}
void silu_mul_inplace(float *gate, const float *up, size_t n, ThreadPool &pool) {
    const SiluMulFn kernel = silu_mul_kernel();
    over_chunks(n, pool, [&](size_t b, size_t c) { kernel(gate + b, up + b, c); });
}

// 16 values at a time through local (aligned) fixed-size arrays, so Eigen evaluates every value in
// whole packets: no scalar peel for alignment and no scalar tail, which would use std::exp instead
// and make a value's result depend on where it sits. The last block is zero-padded.
void ops_detail::silu_mul_generic(float *gate, const float *up, size_t n) {
    using Block = Eigen::Array<float, 16, 1>;
    for (size_t i = 0; i < n; i += 16) {
        const size_t c = std::min<size_t>(16, n - i);
        Block g = Block::Zero(), u = Block::Zero();
        std::copy(gate + i, gate + i + c, g.data());
        std::copy(up + i, up + i + c, u.data());
        g = g / (1.0f + (-g).exp()) * u;
        std::copy(g.data(), g.data() + c, gate + i);
    }
}
void relu_inplace(float *x, size_t n) {
    Arr a(x, idx(n));
    a = a.max(0.0f);
}
void add_inplace(float *y, const float *x, size_t n) {
    Arr(y, idx(n)) += ConstArr(x, idx(n));
}
void scale_add_inplace(float *y, const float *s, const float *x, int rows, int dim) {
    using RowMajor = Eigen::Array<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
    Eigen::Map<RowMajor> Y(y, rows, dim);
    Eigen::Map<const RowMajor> X(x, rows, dim);
    Y += X.rowwise() * ConstArr(s, dim).transpose();
}

void rope_table(float *cos_out, float *sin_out, int n_pos, int head_dim, double theta) {
    int half = head_dim / 2;
    for (int p = 0; p < n_pos; ++p)
        for (int i = 0; i < half; ++i) {
            double inv_freq = std::pow(theta, -2.0 * i / head_dim);
            double a = double(p) * inv_freq;
            cos_out[size_t(p) * half + i] = float(std::cos(a));
            sin_out[size_t(p) * half + i] = float(std::sin(a));
        }
}

void rope_apply(float *x, int n_heads, int head_dim, const float *c, const float *s) {
    int half = head_dim / 2;
    for (int h = 0; h < n_heads; ++h) {
        float *xh = x + size_t(h) * head_dim;
        for (int i = 0; i < half; ++i) {
            float x1 = xh[i], x2 = xh[i + half];
            xh[i] = x1 * c[i] - x2 * s[i];
            xh[i + half] = x2 * c[i] + x1 * s[i];
        }
    }
}

}  // namespace bh07
