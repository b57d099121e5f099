// The body of the trainer's GEMM, included by gemm.cpp and gemm_avx2.cpp (the same source
// compiled for two instruction sets). Define GEMM_NAME before including.
#include <Eigen/Dense>

namespace bh07::train {

void GEMM_NAME(const Gemm &g) {
    using RowMat = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
    using In = Eigen::Map<const RowMat, 0, Eigen::OuterStride<>>;
    using Out = Eigen::Map<RowMat, 0, Eigen::OuterStride<>>;
    Out C(g.C, g.M, g.N, Eigen::OuterStride<>(g.ldc));
    // A is stored M x K (or K x M when transposed); B K x N (or N x K).
    const In A(g.A, g.ta ? g.K : g.M, g.ta ? g.M : g.K, Eigen::OuterStride<>(g.lda));
    const In B(g.B, g.tb ? g.N : g.K, g.tb ? g.K : g.N, Eigen::OuterStride<>(g.ldb));
    auto run = [&](const auto &a, const auto &b) {
        if (g.accumulate)
            C.noalias() += g.alpha * (a * b);
        else
            C.noalias() = g.alpha * (a * b);
    };
    if (g.ta && g.tb) run(A.transpose(), B.transpose());
    else if (g.ta) run(A.transpose(), B);
    else if (g.tb) run(A, B.transpose());
    else run(A, B);
}

}  // namespace bh07::train
