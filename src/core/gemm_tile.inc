// The portable f32 GEMM microkernel (gemm_generic.cpp; gemm_avx2.cpp spells the same algorithm
// with intrinsics).
//
// Weights are pre-packed at load into panels of 16 output columns, k-major:
//   panel[p][k][j] = w[16 p + j][k]   (zero for columns past N)
// so one k step of a 6-row block is 6 broadcasts of x and 16 contiguous weights: 6 x 16 multiply-
// adds held in registers (12 AVX2 vectors), the BLIS/Haswell shape. Each output is one chain of
// multiply-adds in k order, so its value does not depend on how rows or tiles are grouped.

static const int kPanel = 16;
static const int kMr = 6;

template <int MR>
static void panel_block(float *y, const float *x, const float *panel, const float *bias, int N,
                        int K, int n0, int ncols) {
    float acc[MR][kPanel];
    for (int r = 0; r < MR; ++r)
        for (int j = 0; j < kPanel; ++j) acc[r][j] = 0.0f;
    const size_t ks = size_t(K);
    for (int k = 0; k < K; ++k) {
        const float *b = panel + size_t(k) * kPanel;
        for (int r = 0; r < MR; ++r) {
            const float xv = x[size_t(r) * ks + k];
            for (int j = 0; j < kPanel; ++j) acc[r][j] += xv * b[j];
        }
    }
    for (int r = 0; r < MR; ++r)
        for (int j = 0; j < ncols; ++j)
            y[size_t(r) * N + n0 + j] = acc[r][j] + (bias ? bias[n0 + j] : 0.0f);
}

// Columns [16 p, 16 p + 16) of y [M, N] from packed panel p.
static void gemm_panel_impl(float *y, const float *x, const float *packed, const float *bias, int M,
                            int N, int K, int p) {
    const int n0 = p * kPanel, ncols = N - n0 < kPanel ? N - n0 : kPanel;
    const float *panel = packed + size_t(p) * K * kPanel;
    int m = 0;
    for (; m + kMr <= M; m += kMr)
        panel_block<kMr>(y + size_t(m) * N, x + size_t(m) * K, panel, bias, N, K, n0, ncols);
    for (; m < M; ++m)
        panel_block<1>(y + size_t(m) * N, x + size_t(m) * K, panel, bias, N, K, n0, ncols);
}
