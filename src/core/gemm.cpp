#include "core/gemm.h"

#include "core/cpu.h"
#include "core/quant.h"
#include "core/thread_pool.h"

namespace bh07 {

namespace {

constexpr int kTileCols = 16;  // output columns per task: fixed, so sums never depend on threads
constexpr uint32_t kF32 = 0, kQ4_0 = 2, kQ8_0 = 8;

gemm_detail::PanelFn f32_panel() {
    return kernel_path() == KernelPath::kAvx2 ? gemm_detail::panel_avx2
                                              : gemm_detail::panel_generic;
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

size_t packed_f32_floats(int N, int K) {
    return size_t(n_tiles(N)) * kTileCols * size_t(K);
}

void pack_f32_panels(const float *w, int N, int K, float *out) {
    // A blocked transpose: 64 k at a time, so the 16 source row pieces and the 4 KiB of panel they
    // fill all stay in L1.
    constexpr int kChunk = 64;
    for (int p = 0; p < n_tiles(N); ++p) {
        float *panel = out + size_t(p) * K * kTileCols;
        for (int k0 = 0; k0 < K; k0 += kChunk) {
            const int k1 = k0 + kChunk < K ? k0 + kChunk : K;
            for (int j = 0; j < kTileCols; ++j) {
                const int n = p * kTileCols + j;
                if (n >= N) {
                    for (int k = k0; k < k1; ++k) panel[size_t(k) * kTileCols + j] = 0.0f;
                    continue;
                }
                const float *row = w + size_t(n) * K;
                for (int k = k0; k < k1; ++k) panel[size_t(k) * kTileCols + j] = row[k];
            }
        }
    }
}

namespace {
void f32_product(float *y, const float *x, const WeightMatrix &w, const float *bias, int M,
                 ThreadPool &pool) {
    const int N = w.rows, K = w.cols;
    if (w.packed) {
        gemm_detail::PanelFn fn = f32_panel();
        pool.parallel_for(n_tiles(N), [&](int p, int) { fn(y, x, w.packed, bias, M, N, K, p); });
        return;
    }
    const float *wf = w.f32();  // unpacked: plain loops, one column tile per task
    pool.parallel_for(n_tiles(N), [&](int t, int) {
        const int n0 = t * kTileCols, n1 = n0 + kTileCols < N ? n0 + kTileCols : N;
        for (int m = 0; m < M; ++m)
            for (int n = n0; n < n1; ++n) {
                float acc = 0.0f;
                for (int k = 0; k < K; ++k) acc += x[size_t(m) * K + k] * wf[size_t(n) * K + k];
                y[size_t(m) * N + n] = acc + (bias ? bias[n] : 0.0f);
            }
    });
}
}  // namespace

void matmul(float *y, const float *x, const WeightMatrix &w, const float *bias, int M, Exec &ex) {
    const int N = w.rows, K = w.cols;
    if (M <= 0 || N <= 0) return;
    if (w.type == kF32) return f32_product(y, x, w, bias, M, ex.pool);
    if (w.type != kQ8_0 && w.type != kQ4_0) __builtin_trap();  // the loader admits no other
    // The session sizes act_q for its largest product; the check guards that promise.
    if (activation_scratch_bytes(M, K) > ex.act_q_bytes) __builtin_trap();
    ActRows xq;
    xq.base = ex.act_q;
    xq.K = K;
    ex.pool.parallel_for(M, [&](int m, int) {
        quantize_activation_row(x + size_t(m) * K, K, const_cast<float *>(xq.d(m)),
                                const_cast<int32_t *>(xq.sums(m)), const_cast<int8_t *>(xq.q(m)));
    });
    if (w.packed_q && use_avx_vnni()) {  // panels repacked at load for the VNNI kernels
        ex.pool.parallel_for(n_tiles(N), [&](int p, int) {
            if (w.type == kQ8_0)
                quant_detail::qgemm_panel_vnni(y, xq, static_cast<const PanelBlockQ8 *>(w.packed_q),
                                               bias, M, N, p);
            else
                quant_detail::qgemm_panel_q4_vnni(
                    y, xq, static_cast<const PanelBlockQ4 *>(w.packed_q), bias, M, N, p);
        });
        return;
    }
    const auto tile = kernel_path() == KernelPath::kAvx2 ? quant_detail::qgemm_tile_avx2
                                                         : quant_detail::qgemm_tile_generic;
    ex.pool.parallel_for(n_tiles(N), [&](int t, int) {
        const int n0 = t * kTileCols, n1 = n0 + kTileCols < N ? n0 + kTileCols : N;
        tile(y, xq, w.data, w.type, bias, M, N, n0, n1);
    });
}

}  // namespace bh07
