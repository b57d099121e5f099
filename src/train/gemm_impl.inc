// The body of the trainer's GEMM, included by gemm.cpp, gemm_avx2.cpp and gemm_avx512.cpp (the
// same source compiled for three instruction sets). Define GEMM_NAME before including.
//
// Eigen's blocked product is called directly, with its packing panels in the calling thread's
// scratch (train/gemm.h): the expression API would heap-allocate them on every large product.
// The blocking depends only on the product's shape and the fixed caps below, never on the thread
// count, so every element's sum order is fixed.
#include <Eigen/Core>
#include <algorithm>

namespace bh07::train {

namespace {

using Index = Eigen::Index;

class ScratchBlocking : public Eigen::internal::level3_blocking<float, float> {
  public:
    // The product's (M, N, K) as Eigen's row-major specialisation sees it: it computes the
    // transposed, column-major product, so its "rows" are N and its "columns" M.
    ScratchBlocking(Index M, Index N, Index K, float *scratch) {
        m_kc = K, m_mc = N, m_nc = M;
        Eigen::internal::computeProductBlockingSizes<float, float, 1>(m_kc, m_mc, m_nc, Index(1));
        m_kc = std::min<Index>(m_kc, kGemmMaxKc);
        m_mc = std::min<Index>(m_mc, kGemmMaxMc);
        m_nc = std::min<Index>(m_nc, kGemmMaxNc);
        m_blockA = scratch;
        m_blockB = scratch + kGemmMaxKc * kGemmMaxMc;
    }
};

template <int LhsOrder, int RhsOrder>
void run(const Gemm &g, ScratchBlocking &blocking) {
    Eigen::internal::general_matrix_matrix_product<Index, float, LhsOrder, false, float, RhsOrder,
                                                   false, Eigen::RowMajor, 1>::run(g.M, g.N, g.K,
                                                                                   g.A, g.lda, g.B,
                                                                                   g.ldb, g.C, 1,
                                                                                   g.ldc, g.alpha,
                                                                                   blocking);
}

}  // namespace

void GEMM_NAME(const Gemm &g) {
    if (!g.accumulate)
        for (int i = 0; i < g.M; ++i)
            for (int j = 0; j < g.N; ++j) g.C[size_t(i) * g.ldc + j] = 0.0f;
    if (g.M == 0 || g.N == 0 || g.K == 0) return;
    ScratchBlocking blocking(g.M, g.N, g.K, gemm_thread_scratch());
    // op(A) is M x K: row-major as stored, or the transpose of a row-major K x M (column-major).
    constexpr int R = Eigen::RowMajor, C = Eigen::ColMajor;
    if (g.ta && g.tb)
        run<C, C>(g, blocking);
    else if (g.ta)
        run<C, R>(g, blocking);
    else if (g.tb)
        run<R, C>(g, blocking);
    else
        run<R, R>(g, blocking);
}

}  // namespace bh07::train
