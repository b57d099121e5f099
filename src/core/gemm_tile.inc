// The GEMM tile kernel, compiled once per instruction set (see gemm_generic.cpp, gemm_avx2.cpp).
// Each output is a dot product over K accumulated in 8 independent lanes, summed in a fixed
// order; the compiler turns the lane loops into vector instructions for the target.
// Register block: 2 rows of x by 4 rows of w.

static inline float lanes_sum(const float *a) {
    return ((a[0] + a[1]) + (a[2] + a[3])) + ((a[4] + a[5]) + (a[6] + a[7]));
}

static void dot_2x4(const float *x0, const float *x1, const float *w0, const float *w1,
                    const float *w2, const float *w3, int K, float out[2][4]) {
    float a[2][4][8] = {};
    int k = 0;
    for (; k + 8 <= K; k += 8) {
        for (int l = 0; l < 8; ++l) {
            float xa = x0[k + l], xb = x1[k + l];
            float wa = w0[k + l], wb = w1[k + l], wc = w2[k + l], wd = w3[k + l];
            a[0][0][l] += xa * wa;
            a[0][1][l] += xa * wb;
            a[0][2][l] += xa * wc;
            a[0][3][l] += xa * wd;
            a[1][0][l] += xb * wa;
            a[1][1][l] += xb * wb;
            a[1][2][l] += xb * wc;
            a[1][3][l] += xb * wd;
        }
    }
    for (int r = 0; r < 2; ++r)
        for (int c = 0; c < 4; ++c) out[r][c] = lanes_sum(a[r][c]);
    for (; k < K; ++k) {
        out[0][0] += x0[k] * w0[k];
        out[0][1] += x0[k] * w1[k];
        out[0][2] += x0[k] * w2[k];
        out[0][3] += x0[k] * w3[k];
        out[1][0] += x1[k] * w0[k];
        out[1][1] += x1[k] * w1[k];
        out[1][2] += x1[k] * w2[k];
        out[1][3] += x1[k] * w3[k];
    }
}

static float dot_1x1(const float *x, const float *w, int K) {
    float a[8] = {};
    int k = 0;
    for (; k + 8 <= K; k += 8)
        for (int l = 0; l < 8; ++l) a[l] += x[k + l] * w[k + l];
    float s = lanes_sum(a);
    for (; k < K; ++k) s += x[k] * w[k];
    return s;
}

static void gemm_tile_impl(float *y, const float *x, const float *w, const float *bias, int M,
                           int N, int K, int n0, int n1) {
    const size_t k = size_t(K);
    int m = 0;
    for (; m + 2 <= M; m += 2) {
        const float *x0 = x + size_t(m) * k, *x1 = x0 + k;
        int n = n0;
        for (; n + 4 <= n1; n += 4) {
            float o[2][4];
            const float *wn = w + size_t(n) * k;
            dot_2x4(x0, x1, wn, wn + k, wn + 2 * k, wn + 3 * k, K, o);
            for (int c = 0; c < 4; ++c) {
                float b = bias ? bias[n + c] : 0.0f;
                y[size_t(m) * N + n + c] = o[0][c] + b;
                y[size_t(m + 1) * N + n + c] = o[1][c] + b;
            }
        }
        for (; n < n1; ++n) {
            float b = bias ? bias[n] : 0.0f;
            y[size_t(m) * N + n] = dot_1x1(x0, w + size_t(n) * k, K) + b;
            y[size_t(m + 1) * N + n] = dot_1x1(x1, w + size_t(n) * k, K) + b;
        }
    }
    for (; m < M; ++m) {
        const float *x0 = x + size_t(m) * k;
        for (int n = n0; n < n1; ++n)
            y[size_t(m) * N + n] = dot_1x1(x0, w + size_t(n) * k, K) + (bias ? bias[n] : 0.0f);
    }
}
