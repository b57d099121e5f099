// The row loop the SIMD f32 panel kernels share (gemm_avx2.cpp, gemm_avx512.cpp, gemm_neon.cpp),
// included inside each kernel file's anonymous namespace so every ISA keeps its own copy. The including file
// defines kPanel, kMr and `template <int MR, class Panel> void block(...)`: MR rows x kPanel
// columns in registers. Full blocks of kMr rows first; the last M % kMr rows as one block of that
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
