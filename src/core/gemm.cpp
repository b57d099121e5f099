#include "core/gemm.h"

#include "core/cpu.h"
#include "core/quant.h"
#include "core/thread_pool.h"

namespace bh07 {

namespace {

constexpr int kTileCols = 16;  // output columns per task: fixed, so sums never depend on threads
constexpr uint32_t kF32 = 0, kQ4_0 = 2, kQ8_0 = 8;

gemm_detail::TileFn f32_tile() {
    return kernel_path() == KernelPath::kAvx2 ? gemm_detail::tile_avx2 : gemm_detail::tile_generic;
}

int n_tiles(int N) {
    return (N + kTileCols - 1) / kTileCols;
}

}  // namespace

const char *gemm_path_name() {
    return kernel_path_name(kernel_path());
}

size_t activation_scratch_bytes(int max_rows, int max_cols) {
    ActRows a;
    a.K = max_cols / kQBlock * kQBlock;
    return size_t(max_rows) * a.row_bytes();
}

void matmul(float *y, const float *x, const float *w, const float *bias, int M, int N, int K,
            ThreadPool &pool) {
    if (M <= 0 || N <= 0) return;
    gemm_detail::TileFn fn = f32_tile();
    pool.parallel_for(n_tiles(N), [&](int t, int) {
        int n0 = t * kTileCols;
        int n1 = n0 + kTileCols < N ? n0 + kTileCols : N;
        fn(y, x, w, bias, M, N, K, n0, n1);
    });
}

void matmul(float *y, const float *x, const WeightMatrix &w, const float *bias, int M, Exec &ex) {
    const int N = w.rows, K = w.cols;
    if (w.type == kF32) return matmul(y, x, w.f32(), bias, M, N, K, ex.pool);
    if (M <= 0 || N <= 0) return;
    if (w.type != kQ8_0 && w.type != kQ4_0) __builtin_trap();  // the loader admits no other
    // The session sizes act_q for its largest product; the check guards that promise.
    if (activation_scratch_bytes(M, K) > ex.act_q_bytes) __builtin_trap();
    ActRows xq;
    xq.base = ex.act_q;
    xq.K = K;
    ex.pool.parallel_for(M, [&](int m, int) {
        quantize_activation_row(x + size_t(m) * K, K, const_cast<float *>(xq.d(m)),
                                const_cast<int8_t *>(xq.q(m)));
    });
    const auto tile = kernel_path() == KernelPath::kAvx2 ? quant_detail::qgemm_tile_avx2
                                                         : quant_detail::qgemm_tile_generic;
    ex.pool.parallel_for(n_tiles(N), [&](int t, int) {
        const int n0 = t * kTileCols, n1 = n0 + kTileCols < N ? n0 + kTileCols : N;
        tile(y, xq, w.data, w.type, bias, M, N, n0, n1);
    });
}

}  // namespace bh07
