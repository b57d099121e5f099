#include "core/gemm.h"

#include <algorithm>

#include "core/cpu.h"
#include "core/quant.h"
#include "core/thread_pool.h"

namespace bh07 {

namespace {

constexpr int kTileCols = 16;  // output columns per task: fixed, so sums never depend on threads

int n_tiles(int N) {
    return (N + kTileCols - 1) / kTileCols;
}

}  // namespace

size_t activation_scratch_bytes(int max_rows, int max_cols) {
    ActRows a;
    a.K = max_cols / kQBlock * kQBlock;
    const size_t bf16_row = size_t(max_cols + 1) / 2 * 4;
    // ActGroups' rows are ActRows' bytes, rounded up to whole groups.
    const size_t rows = size_t(ActGroups::groups(max_rows)) * ActGroups::kRows;
    return rows * std::max(a.row_bytes(), bf16_row);
}

size_t packed_half_count(int N, int K) {
    return packed_f32_floats(N, K);
}

void pack_half_panels(const uint16_t *w, int N, int K, uint16_t *out) {
    for (int p = 0; p < n_tiles(N); ++p) {
        uint16_t *panel = out + size_t(p) * K * kTileCols;
        for (int j = 0; j < kTileCols; ++j) {
            const int n = p * kTileCols + j;
            for (int k = 0; k < K; ++k)
                panel[size_t(k) * kTileCols + j] = n < N ? w[size_t(n) * K + k] : uint16_t(0);
        }
    }
}

size_t packed_bf16_halves(int N, int K) {
    return size_t(n_tiles(N)) * kTileCols * size_t((K + 1) / 2 * 2);
}

void pack_bf16_panels(const uint16_t *w, int N, int K, uint16_t *out) {
    const int K2 = (K + 1) / 2;
    for (int p = 0; p < n_tiles(N); ++p) {
        uint16_t *panel = out + size_t(p) * K2 * 2 * kTileCols;
        for (int j = 0; j < kTileCols; ++j) {
            const int n = p * kTileCols + j;
            for (int k = 0; k < 2 * K2; ++k)
                panel[(size_t(k / 2) * kTileCols + j) * 2 + k % 2] =
                    n < N && k < K ? w[size_t(n) * K + k] : uint16_t(0);
        }
    }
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

// The kernels each product calls, decided once per process with the table's rows (table()).
struct Chosen {
    gemm_detail::PanelFn f32_panel;
    decltype(&gemm_detail::panel_half_avx2) half_panel;
    int f32_panels;  // panels per task of the two above (gemm.h, PanelFn)
    decltype(&quantize_activation_row) quantize;
    decltype(&quant_detail::qgemm_tile_generic) tile;
};
const Chosen &chosen();

// Runs fn(first panel, panel count) over the panels of N columns, chosen().f32_panels per task.
// Each output is computed whole by one task, so the grouping does not change any value.
template <class F>
void over_panel_groups(ThreadPool &pool, int N, F &&fn) {
    const int panels = n_tiles(N), per = chosen().f32_panels;
    pool.parallel_for((panels + per - 1) / per,
                      [&](int t, int) { fn(t * per, std::min(per, panels - t * per)); });
}

void f32_product(float *y, const float *x, const WeightMatrix &w, const float *bias, int M,
                 Exec &ex) {
    const int N = w.rows, K = w.cols;
    if (w.packed) {
        gemm_detail::PanelFn fn = chosen().f32_panel;
        over_panel_groups(ex.pool, N,
                          [&](int p, int np) { fn(y, x, w.packed, bias, M, N, K, p, np); });
        return;
    }
    const float *wf = w.f32();  // unpacked: plain loops, one column tile per task
    ex.pool.parallel_for(n_tiles(N), [&](int t, int) {
        const int n0 = t * kTileCols, n1 = n0 + kTileCols < N ? n0 + kTileCols : N;
        for (int m = 0; m < M; ++m)
            for (int n = n0; n < n1; ++n) {
                float acc = 0.0f;
                for (int k = 0; k < K; ++k) acc += x[size_t(m) * K + k] * wf[size_t(n) * K + k];
                y[size_t(m) * N + n] = acc + (bias ? bias[n] : 0.0f);
            }
    });
}

// f16/bf16 in 16-bit panels, widened as loaded.
void half_product(float *y, const float *x, const WeightMatrix &w, const float *bias, int M,
                  Exec &ex) {
    if (!w.packed_q) __builtin_trap();  // the loader made the panels
    const int N = w.rows, K = w.cols;
    const auto *panels = static_cast<const uint16_t *>(w.packed_q);
    const bool bf16 = w.type == WeightType::kBF16;
    const auto fn = chosen().half_panel;
    over_panel_groups(ex.pool, N,
                      [&](int p, int np) { fn(y, x, panels, bf16, bias, M, N, K, p, np); });
}

// Runs fn(panel, panels, m0, rows) over every group of `per` panels of 16 columns (the last may
// have fewer) and every chunk of rows (whole 12-row blocks, so whole ActGroups too). A chunk's
// converted activations (row_bytes each) stay in L2 while every panel passes over them, rather
// than all M rows streaming from L3 once per panel; each panel's weights are then read once per
// chunk. 512 KiB is half a typical 1-2 MiB L2, the rest left for the panel being read (larger
// chunks mean fewer weight passes: tried 192, 384, 640 and 1024 KiB, differences within this
// machine's noise). A row's result does not depend on the rows it is grouped with, so neither the
// chunking nor the threads change any output.
template <class F>
void over_row_chunks(ThreadPool &pool, int M, int N, size_t row_bytes, int per, F &&fn) {
    constexpr size_t kChunkBytes = 512 << 10;
    static_assert(12 % ActGroups::kRows == 0, "chunks start at a group");
    const int panels = n_tiles(N), groups = (panels + per - 1) / per;
    const int chunk = std::max(12, int(kChunkBytes / row_bytes) / 12 * 12);
    const int chunks = (M + chunk - 1) / chunk;
    pool.parallel_for(chunks * groups, [&](int t, int) {
        const int m0 = t / groups * chunk, p = t % groups * per;
        fn(p, std::min(per, panels - p), m0, std::min(chunk, M - m0));
    });
}

// The panel kernels of one instruction set that read ActRows a panel at a time, by weight type:
// the 256-bit VNNI ones and AArch64's sdot ones. S8 is the panel type of their q8_0 copy.
struct VnniPanels {
    using S8 = PanelBlockQ8;
    template <class Block>
    static void run(float *y, const ActRows &x, const Block *w, const float *bias, int M, int N,
                    int p) {
        quant_detail::qgemm_panel_avxvnni(y, x, w, bias, M, N, p);
    }
};
struct NeonDotPanels {
    using S8 = PanelBlockS8;
    template <class Block>
    static void run(float *y, const ActRows &x, const Block *w, const float *bias, int M, int N,
                    int p) {
        quant_detail::qgemm_panel_neon_dot(y, x, w, bias, M, N, p);
    }
};

// Calls k(panels) with the matrix's copy as the panel type of its weight type.
template <class S8, class F>
void with_panels(const WeightMatrix &w, F &&k) {
    switch (w.type) {
        case WeightType::kQ8_0:
            return k(static_cast<const S8 *>(w.packed_q));
        case WeightType::kQ4_K:
            return k(static_cast<const PanelBlockQ4K *>(w.packed_q));
        default:
            return k(static_cast<const PanelBlockQ4 *>(w.packed_q));
    }
}

// q8_0/q4_0/q4_k panels repacked at load, by a kernel family above.
template <class Kernels>
void row_panel_product(float *y, const ActRows &xq, const WeightMatrix &w, const float *bias, int M,
                       Exec &ex) {
    const int N = w.rows;
    over_row_chunks(ex.pool, M, N, xq.row_bytes(), 1, [&](int p, int, int m0, int rows) {
        ActRows part = xq;
        part.base += size_t(m0) * xq.row_bytes();
        float *yc = y + size_t(m0) * N;
        with_panels<typename Kernels::S8>(
            w, [&](const auto *panels) { Kernels::run(yc, part, panels, bias, rows, N, p); });
    });
}

// bf16 panels, by the AVX-512 BF16 kernel: activations converted to bf16 pairs first.
void bf16_product(float *y, const float *x, const WeightMatrix &w, const float *bias, int M,
                  Exec &ex) {
    if (!w.packed_q) __builtin_trap();
    const int N = w.rows, K = w.cols, K2 = (K + 1) / 2;
    auto *xb = reinterpret_cast<uint16_t *>(ex.act_q);
    ex.pool.parallel_for(M, [&](int m, int) {
        gemm_detail::convert_row_bf16(x + size_t(m) * K, K, xb + size_t(m) * K2 * 2);
    });
    const auto *panels = static_cast<const uint16_t *>(w.packed_q);
    over_row_chunks(ex.pool, M, N, size_t(K2) * 4, 1, [&](int p, int, int m0, int rows) {
        gemm_detail::panel_avx512bf16(y + size_t(m0) * N, xb + size_t(m0) * K2 * 2, panels, bias,
                                      rows, N, K, p);
    });
}

// q8_0/q4_0: x quantised to q8_0 rows first, then the repacked panels (VNNI) or the stored
// blocks (tiles).
ActRows quantize_rows(const float *x, int M, int K, Exec &ex) {
    ActRows xq;
    xq.base = ex.act_q;
    xq.K = K;
    const auto quantize = chosen().quantize;
    ex.pool.parallel_for(M, [&](int m, int) {
        quantize(x + size_t(m) * K, K, const_cast<float *>(xq.d(m)),
                 const_cast<int32_t *>(xq.neg_sums(m)), const_cast<int8_t *>(xq.q(m)), 1, kQBlock);
    });
    return xq;
}
void int8_tile_product(float *y, const float *x, const WeightMatrix &w, const float *bias, int M,
                       Exec &ex) {
    const int N = w.rows;
    // q4_k's tiles read its sub-block rows (BlockQ4KSub), which the loader makes.
    const bool q4_k = w.type == WeightType::kQ4_K;
    if (q4_k && !w.packed_q) __builtin_trap();
    const void *blocks = q4_k ? w.packed_q : w.data;
    const ActRows xq = quantize_rows(x, M, w.cols, ex);
    const auto tile = chosen().tile;
    ex.pool.parallel_for(n_tiles(N), [&](int t, int) {
        const int n0 = t * kTileCols, n1 = n0 + kTileCols < N ? n0 + kTileCols : N;
        tile(y, xq, blocks, w.type, bias, M, N, n0, n1);
    });
}

// The repacked panels the loader makes on a VNNI or sdot CPU (a q8_0/q4_0 matrix without them,
// as some tests build, takes the tiles).
template <class Kernels>
void int8_panel_product(float *y, const float *x, const WeightMatrix &w, const float *bias, int M,
                        Exec &ex) {
    if (!w.packed_q) return int8_tile_product(y, x, w, bias, M, ex);
    row_panel_product<Kernels>(y, quantize_rows(x, M, w.cols, ex), w, bias, M, ex);
}
constexpr auto int8_vnni_product = int8_panel_product<VnniPanels>;
constexpr auto int8_neon_dot_product = int8_panel_product<NeonDotPanels>;

// The same panels by the AVX-512 VNNI kernel, x quantised into ActGroups.
void int8_vnni512_product(float *y, const float *x, const WeightMatrix &w, const float *bias, int M,
                          Exec &ex) {
    if (!w.packed_q) return int8_tile_product(y, x, w, bias, M, ex);
    const int N = w.rows, K = w.cols, R = ActGroups::kRows;
    ActGroups xg;
    xg.base = ex.act_q;
    xg.K = K;
    const auto quantize = chosen().quantize;
    // One task per group: a group's six rows share cache lines (each block interleaves them), so
    // rows of one group quantised on different cores would fight over those lines (at 2 threads
    // that made the quantisation about 10x slower, a third of a 64-row product's time).
    ex.pool.parallel_for(ActGroups::groups(M), [&](int g, int) {
        for (int m = g * R; m < std::min(M, g * R + R); ++m)
            quantize_group_row(xg, m, x + size_t(m) * K, quantize);
    });
    over_row_chunks(ex.pool, M, N, xg.group_bytes() / R, 2, [&](int p, int np, int m0, int rows) {
        ActGroups part = xg;
        part.base = const_cast<uint8_t *>(xg.block(m0 / R, 0));
        float *yc = y + size_t(m0) * N;
        with_panels<PanelBlockQ8>(w, [&](const auto *panels) {
            quant_detail::qgemm_panel_avx512vnni(yc, part, panels, bias, rows, N, p, np);
        });
    });
}

size_t q8_panel_bytes(int N, int K) {
    return panel_q8_blocks(N, K) * sizeof(PanelBlockQ8);
}
size_t s8_panel_bytes(int N, int K) {
    return panel_q8_blocks(N, K) * sizeof(PanelBlockS8);
}
size_t q4_panel_bytes(int N, int K) {
    return panel_q4_blocks(N, K) * sizeof(PanelBlockQ4);
}
size_t q4k_panel_bytes(int N, int K) {
    return panel_q4_blocks(N, K) * sizeof(PanelBlockQ4K);
}
size_t q4k_row_bytes(int N, int K) {
    return size_t(N) * size_t(K / kQBlock) * sizeof(BlockQ4KSub);
}
size_t half_panel_bytes(int N, int K) {
    return packed_half_count(N, K) * 2;
}
size_t bf16_panel_bytes(int N, int K) {
    return packed_bf16_halves(N, K) * 2;
}
void make_q8_panels(const void *src, int N, int K, void *out) {
    repack_q8_0_panels(static_cast<const BlockQ8_0 *>(src), N, K, static_cast<PanelBlockQ8 *>(out));
}
void make_s8_panels(const void *src, int N, int K, void *out) {
    repack_q8_0_panels_signed(static_cast<const BlockQ8_0 *>(src), N, K,
                              static_cast<PanelBlockS8 *>(out));
}
void make_q4_panels(const void *src, int N, int K, void *out) {
    repack_q4_0_panels(static_cast<const BlockQ4_0 *>(src), N, K, static_cast<PanelBlockQ4 *>(out));
}
void make_q4k_panels(const void *src, int N, int K, void *out) {
    repack_q4_k_panels(static_cast<const BlockQ4K *>(src), N, K, static_cast<PanelBlockQ4K *>(out));
}
void make_q4k_rows(const void *src, int N, int K, void *out) {
    repack_q4_k_rows(static_cast<const BlockQ4K *>(src), N, K, static_cast<BlockQ4KSub *>(out));
}
void make_half_panels(const void *src, int N, int K, void *out) {
    pack_half_panels(static_cast<const uint16_t *>(src), N, K, static_cast<uint16_t *>(out));
}
void make_bf16_panels(const void *src, int N, int K, void *out) {
    pack_bf16_panels(static_cast<const uint16_t *>(src), N, K, static_cast<uint16_t *>(out));
}

// The one place that asks the CPU (core/cpu.h) which kernels to run, once per process.
struct Table {
    WeightKernels f32, f16, bf16, q8_0, q4_0, q4_k;
    Chosen k;
    int attention_width;
};
const Table &table() {
    static const Table t = [] {
        const bool avx2 = kernel_path() == KernelPath::kAvx2;
        const bool neon = kernel_path() == KernelPath::kNeon;
        const bool avx512 = use_avx512(), bf16_dot = use_avx512_bf16();
        Table r;
        r.k.f32_panel = avx512 ? gemm_detail::panel_avx512
                        : avx2 ? gemm_detail::panel_avx2
                        : neon ? gemm_detail::panel_neon
                               : gemm_detail::panel_generic;
        r.k.half_panel = avx512 ? gemm_detail::panel_half_avx512
                         : neon ? gemm_detail::panel_half_neon
                                : gemm_detail::panel_half_avx2;
        r.k.f32_panels = avx512 ? 2 : 1;
        r.k.quantize = avx2 ? quant_detail::quantize_activation_row_avx2 : quantize_activation_row;
        r.k.tile = avx2 ? quant_detail::qgemm_tile_avx2 : quant_detail::qgemm_tile_generic;
        // The int8 kernel that reads panels, and the panels it reads for q8_0 (nullptr: tiles).
        WeightKernels::Product int8_panels = nullptr;
        size_t (*q8_bytes)(int, int) = q8_panel_bytes;
        void (*q8_copy)(const void *, int, int, void *) = make_q8_panels;
        switch (int8_path()) {
            case Int8Path::kAvx512Vnni:
                int8_panels = int8_vnni512_product;
                break;
            case Int8Path::kAvxVnni:
                int8_panels = int8_vnni_product;
                break;
            case Int8Path::kNeonDot:
                int8_panels = int8_neon_dot_product;
                q8_bytes = s8_panel_bytes, q8_copy = make_s8_panels;
                break;
            case Int8Path::kTile:
                break;
        }
        const bool int8_copy = int8_panels != nullptr;
        r.attention_width = avx512 ? 16 : avx2 ? 8 : neon ? 4 : 1;
        r.f32 = {"f32", false, nullptr, nullptr, true, false, f32_product};
        // f16/bf16: 16-bit panels where a kernel reads them (AVX2, NEON), else widened to f32.
        const bool half = avx2 || neon;
        r.f16 = half ? WeightKernels{"f16", false, half_panel_bytes, make_half_panels,
                                     false, false, half_product}
                     : WeightKernels{"f16", false, nullptr, nullptr, true, false, f32_product};
        r.bf16 = bf16_dot ? WeightKernels{"bf16", false, bf16_panel_bytes, make_bf16_panels,
                                          false,  true,  bf16_product}
                 : half   ? WeightKernels{"bf16", false, half_panel_bytes, make_half_panels,
                                        false,  false, half_product}
                        : WeightKernels{"bf16", false, nullptr, nullptr, true, false, f32_product};
        r.q8_0 =
            int8_copy
                ? WeightKernels{"q8_0", true, q8_bytes, q8_copy, false, true, int8_panels}
                : WeightKernels{"q8_0", true, nullptr, nullptr, false, true, int8_tile_product};
        r.q4_0 = int8_copy ? WeightKernels{"q4_0", true, q4_panel_bytes, make_q4_panels,
                                           false,  true, int8_panels}
                           : WeightKernels{"q4_0", true, nullptr,          nullptr,
                                           false,  true, int8_tile_product};
        // q4_k is never read as stored: the panels, or the tiles' sub-block rows.
        r.q4_k = int8_copy ? WeightKernels{"q4_k", true, q4k_panel_bytes, make_q4k_panels,
                                           false,  true, int8_panels}
                           : WeightKernels{"q4_k", true, q4k_row_bytes,    make_q4k_rows,
                                           false,  true, int8_tile_product};
        return r;
    }();
    return t;
}

const Chosen &chosen() {
    return table().k;
}

}  // namespace

int attention_row_width() {
    return table().attention_width;
}

const WeightKernels *weight_kernels(WeightType type) {
    const Table &t = table();
    switch (type) {
        case WeightType::kF32:
            return &t.f32;
        case WeightType::kF16:
            return &t.f16;
        case WeightType::kBF16:
            return &t.bf16;
        case WeightType::kQ8_0:
            return &t.q8_0;
        case WeightType::kQ4_0:
            return &t.q4_0;
        case WeightType::kQ4_K:
            return &t.q4_k;
    }
    return nullptr;
}

void matmul(float *y, const float *x, const WeightMatrix &w, const float *bias, int M, Exec &ex) {
    if (M <= 0 || w.rows <= 0) return;
    const WeightKernels *k = weight_kernels(w.type);
    // The loader admits no other types; the session sizes act_q for its largest product.
    if (!k) __builtin_trap();
    if (k->converts_activations && activation_scratch_bytes(M, w.cols) > ex.act_q_bytes)
        __builtin_trap();
    k->product(y, x, w, bias, M, ex);
}

}  // namespace bh07
