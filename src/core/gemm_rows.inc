// The row loop the SIMD f32 panel kernels share (gemm_avx2.cpp, gemm_avx512.cpp, gemm_neon.cpp),
// included inside each kernel file's anonymous namespace so every ISA keeps its own copy. The including file
// defines kPanel, kMr, the panel readers F32Panel, F16Panel and BF16Panel, and
// `template <int MR, class Panel> void block(...)`: MR rows x kPanel columns in registers. Full blocks of kMr rows first; the last M % kMr rows as one block of that
// many (not single rows).

// The last `left` rows, as one block of that many.
template <int MR, class Panel>
void tail(int left, float *y, const float *x, Panel panel, const float *bias, int N, int K, int n0,
          int ncols) {
    if (left == MR) return block<MR>(y, x, panel, bias, N, K, n0, ncols);
    if constexpr (MR > 1) tail<MR - 1>(left, y, x, panel, bias, N, K, n0, ncols);
}

template <class Panel>
void rows(float *y, const float *x, Panel panel, const float *bias, int M, int N, int K, int n0) {
    const int ncols = N - n0 < kPanel ? N - n0 : kPanel;
    int m = 0;
    for (; m + kMr <= M; m += kMr)
        block<kMr>(y + size_t(m) * N, x + size_t(m) * K, panel, bias, N, K, n0, ncols);
    if (m < M)
        tail<kMr - 1>(M - m, y + size_t(m) * N, x + size_t(m) * K, panel, bias, N, K, n0, ncols);
}

// Panels p .. p + np - 1 of f32 panels, or of f16/bf16 panels widened as loaded: the bodies of
// each file's panel_<isa> and panel_half_<isa>.
inline void f32_panels(float *y, const float *x, const float *packed, const float *bias, int M,
                       int N, int K, int p, int np) {
    for (int q = p; q < p + np; ++q)
        rows(y, x, F32Panel{packed + size_t(q) * K * kPanel}, bias, M, N, K, q * kPanel);
}
inline void half_panels(float *y, const float *x, const uint16_t *packed, bool bf16,
                        const float *bias, int M, int N, int K, int p, int np) {
    for (int q = p; q < p + np; ++q) {
        const uint16_t *w = packed + size_t(q) * K * kPanel;
        if (bf16)
            rows(y, x, BF16Panel{w}, bias, M, N, K, q * kPanel);
        else
            rows(y, x, F16Panel{w}, bias, M, N, K, q * kPanel);
    }
}
