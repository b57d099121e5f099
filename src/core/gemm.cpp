#include "core/gemm.h"

#include <algorithm>

#include "core/cpu.h"
#include "core/ops.h"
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
};
const Chosen &chosen();

// ------------------------------------------------------------------------- the cut into tasks

// `per` panels per task. Rows are cut in chunks where the kernels read converted activations of
// row_bytes each (0: every task takes all M rows): a chunk (whole 12-row blocks, so whole
// ActGroups too) stays in L2 while every panel passes over it, rather than all M rows streaming
// from L3 once per panel; each panel's weights are then read once per chunk. 512 KiB is half a
// typical 1-2 MiB L2, the rest left for the panel being read (larger chunks mean fewer weight
// passes: tried 192, 384, 640 and 1024 KiB, differences within this machine's noise).
ProductSplit cut(int M, int N, int per, size_t row_bytes) {
    constexpr size_t kChunkBytes = 512 << 10;
    static_assert(12 % ActGroups::kRows == 0, "chunks start at a group");
    ProductSplit s;
    s.per = per;
    s.panels = n_tiles(N);
    s.groups = (s.panels + per - 1) / per;
    s.chunk =
        row_bytes == 0 ? std::max(M, 1) : std::max(12, int(kChunkBytes / row_bytes) / 12 * 12);
    s.chunks = (M + s.chunk - 1) / s.chunk;
    return s;
}

// ------------------------------------------------------------------------- f32, f16, bf16

ProductSplit f32_split(const WeightMatrix &w, int M, int) {
    return cut(M, w.rows, w.packed ? chosen().f32_panels : 1, 0);
}
void f32_run(float *y, const float *x, const WeightMatrix &w, const float *bias, int,
             const ProductTask &t, Exec &) {
    const int N = w.rows, K = w.cols;
    y += size_t(t.m0) * N;
    x += size_t(t.m0) * K;
    if (w.packed) return chosen().f32_panel(y, x, w.packed, bias, t.rows, N, K, t.p, t.np);
    const float *wf = w.f32();  // unpacked: plain loops
    const int n0 = t.p * kTileCols, n1 = std::min(N, (t.p + t.np) * kTileCols);
    for (int m = 0; m < t.rows; ++m)
        for (int n = n0; n < n1; ++n) {
            float acc = 0.0f;
            for (int k = 0; k < K; ++k) acc += x[size_t(m) * K + k] * wf[size_t(n) * K + k];
            y[size_t(m) * N + n] = acc + (bias ? bias[n] : 0.0f);
        }
}

// f16/bf16 in 16-bit panels, widened as loaded.
ProductSplit half_split(const WeightMatrix &w, int M, int) {
    return cut(M, w.rows, chosen().f32_panels, 0);
}
void half_run(float *y, const float *x, const WeightMatrix &w, const float *bias, int,
              const ProductTask &t, Exec &) {
    if (!w.packed_q) __builtin_trap();  // the loader made the panels
    chosen().half_panel(y + size_t(t.m0) * w.rows, x + size_t(t.m0) * w.cols,
                        static_cast<const uint16_t *>(w.packed_q), w.type == WeightType::kBF16,
                        bias, t.rows, w.rows, w.cols, t.p, t.np);
}

// bf16 panels, by the AVX-512 BF16 kernel: activations converted to bf16 pairs first.
size_t bf16_row_bytes(int K) {
    return size_t((K + 1) / 2) * 4;
}
void bf16_convert(const float *x, const WeightMatrix &w, int M, Exec &ex) {
    const int K = w.cols;
    auto *xb = reinterpret_cast<uint16_t *>(ex.act_q);
    ex.pool.parallel_for(M, [&](int m, int) {
        gemm_detail::convert_row_bf16(x + size_t(m) * K, K, xb + size_t(m) * bf16_row_bytes(K) / 2);
    });
}
ProductSplit bf16_split(const WeightMatrix &w, int M, int) {
    return cut(M, w.rows, 1, bf16_row_bytes(w.cols));
}
void bf16_run(float *y, const float *, const WeightMatrix &w, const float *bias, int,
              const ProductTask &t, Exec &ex) {
    if (!w.packed_q) __builtin_trap();
    const int N = w.rows, K = w.cols;
    const auto *xb = reinterpret_cast<const uint16_t *>(ex.act_q);
    gemm_detail::panel_avx512bf16(y + size_t(t.m0) * N, xb + size_t(t.m0) * bf16_row_bytes(K) / 2,
                                  static_cast<const uint16_t *>(w.packed_q), bias, t.rows, N, K,
                                  t.p);
}

// ------------------------------------------------------------------------- int8

// q8_0/q4_0/q4_k: x quantised to q8_0 rows first (ActRows), then the stored blocks (the portable
// tiles) or the repacked panels of the 256-bit VNNI, AVX2 or sdot kernels. A matrix without panels
// (some tests build them) takes the portable tiles on every path.
// x's converted rows (ActRows or ActGroups) for w's products, where convert put them.
template <class Act = ActRows>
Act converted(const WeightMatrix &w, Exec &ex) {
    Act a;
    a.base = ex.act_q;
    a.K = w.cols;
    return a;
}
void rows_convert(const float *x, const WeightMatrix &w, int M, Exec &ex) {
    const ActRows xq = converted(w, ex);
    const auto quantize = chosen().quantize;
    ex.pool.parallel_for(M, [&](int m, int) {
        quantize(x + size_t(m) * xq.K, xq.K, const_cast<float *>(xq.d(m)),
                 const_cast<int32_t *>(xq.neg_sums(m)), const_cast<int8_t *>(xq.q(m)), 1, kQBlock);
    });
}
ProductSplit tile_split(const WeightMatrix &w, int M, int) {
    return cut(M, w.rows, 1, 0);
}
// tile_split never cuts the rows: a task is one tile of columns for all M rows.
void tile_run(float *y, const float *, const WeightMatrix &w, const float *bias, int M,
              const ProductTask &t, Exec &ex) {
    // q4_k's tiles read its sub-block rows (BlockQ4KSub), which the loader makes.
    const bool q4_k = w.type == WeightType::kQ4_K;
    if (q4_k && !w.packed_q) __builtin_trap();
    const int N = w.rows, n0 = t.p * kTileCols, n1 = std::min(N, n0 + kTileCols);
    quant_detail::qgemm_tile_generic(y, converted(w, ex), q4_k ? w.packed_q : w.data, w.type, bias,
                                     M, N, n0, n1);
}

// The panel kernels of one instruction set that read ActRows a panel at a time, by weight type:
// the 256-bit VNNI ones, AVX2's maddubs ones and AArch64's sdot ones. S8 is the panel type of
// their q8_0 copy.
struct VnniPanels {
    using S8 = PanelBlockQ8;
    template <class Block>
    static void run(float *y, const ActRows &x, const Block *w, const float *bias, int M, int N,
                    int p) {
        quant_detail::qgemm_panel_avxvnni(y, x, w, bias, M, N, p);
    }
};
struct Avx2Panels {
    using S8 = PanelBlockS8;
    template <class Block>
    static void run(float *y, const ActRows &x, const Block *w, const float *bias, int M, int N,
                    int p) {
        quant_detail::qgemm_panel_avx2(y, x, w, bias, M, N, p);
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

size_t act_row_bytes(int K) {
    ActRows a;
    a.K = K;
    return a.row_bytes();
}
ProductSplit row_panel_split(const WeightMatrix &w, int M, int) {
    return w.packed_q ? cut(M, w.rows, 1, act_row_bytes(w.cols)) : tile_split(w, M, 1);
}
template <class Kernels>
void row_panel_run(float *y, const float *x, const WeightMatrix &w, const float *bias, int M,
                   const ProductTask &t, Exec &ex) {
    if (!w.packed_q) return tile_run(y, x, w, bias, M, t, ex);
    ActRows part = converted(w, ex);
    part.base += size_t(t.m0) * part.row_bytes();
    float *yc = y + size_t(t.m0) * w.rows;
    with_panels<typename Kernels::S8>(
        w, [&](const auto *panels) { Kernels::run(yc, part, panels, bias, t.rows, w.rows, t.p); });
}

// The same panels by the AVX-512 VNNI kernel, x quantised into ActGroups.
void groups_convert(const float *x, const WeightMatrix &w, int M, Exec &ex) {
    if (!w.packed_q) return rows_convert(x, w, M, ex);
    const ActGroups xg = converted<ActGroups>(w, ex);
    const int R = ActGroups::kRows, K = w.cols;
    const auto quantize = chosen().quantize;
    // One task per group: a group's six rows share cache lines (each block interleaves them), so
    // rows of one group quantised on different cores would fight over those lines (at 2 threads
    // that made the quantisation about 10x slower, a third of a 64-row product's time).
    ex.pool.parallel_for(ActGroups::groups(M), [&](int g, int) {
        for (int m = g * R; m < std::min(M, g * R + R); ++m)
            quantize_group_row(xg, m, x + size_t(m) * K, quantize);
    });
}
// A task is a run of panel pairs, about kRunsPerThread runs per thread, rather than one pair: the
// kernel asks for the next pair's weights while a pair's later row groups read it from L2 (memory
// is idle then), so only a run's first pair waits on memory. On a 20-row denoising step, whose
// weights come from memory, that took a 3072 x 1024 product from 0.20-0.22 to 0.14-0.15 ms (2
// threads, a Zen 5 EPYC; 64 rows: 0.45 to 0.36-0.38 ms); with the weights in cache it changes
// little. More runs balance threads of uneven speed better, fewer wait on memory less often:
// 12, 6 and 3 runs per thread took 0.168, 0.161 and 0.154 ms there.
constexpr int kRunsPerThread = 3;
ProductSplit groups_split(const WeightMatrix &w, int M, int threads) {
    if (!w.packed_q) return tile_split(w, M, 1);
    ActGroups xg;
    xg.K = w.cols;
    const int pairs = (n_tiles(w.rows) + 1) / 2;
    const int run = std::max(1, pairs / (kRunsPerThread * std::max(1, threads)));
    return cut(M, w.rows, 2 * run, xg.group_bytes() / ActGroups::kRows);
}
void groups_run(float *y, const float *x, const WeightMatrix &w, const float *bias, int M,
                const ProductTask &t, Exec &ex) {
    if (!w.packed_q) return tile_run(y, x, w, bias, M, t, ex);
    ActGroups part = converted<ActGroups>(w, ex);
    part.base = const_cast<uint8_t *>(part.block(t.m0 / ActGroups::kRows, 0));
    float *yc = y + size_t(t.m0) * w.rows;
    with_panels<PanelBlockQ8>(w, [&](const auto *panels) {
        quant_detail::qgemm_panel_avx512vnni(yc, part, panels, bias, t.rows, w.rows, t.p, t.np);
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

// A product's three parts (WeightKernels), and a table row made of them.
struct Product {
    decltype(WeightKernels::convert) convert;
    decltype(WeightKernels::split) split;
    decltype(WeightKernels::run) run;
};
WeightKernels row(const char *name, bool quantised, size_t (*copy_bytes)(int, int),
                  void (*make_copy)(const void *, int, int, void *), bool widen, bool converts,
                  const Product &p) {
    return {name, quantised, copy_bytes, make_copy, widen, converts, p.convert, p.split, p.run};
}

// The one place that asks the CPU (core/cpu.h) which kernels to run, once per process.
struct Table {
    WeightKernels f32, f16, bf16, q8_0, q4_0, q4_k;
    Chosen k;
    int attention_width;
    bool attention_bf16;
    SiluMulFn silu_mul;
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
        // The int8 kernel that reads panels, and the panels it reads for q8_0 (none: tiles).
        Product int8_panels{};
        size_t (*q8_bytes)(int, int) = q8_panel_bytes;
        void (*q8_copy)(const void *, int, int, void *) = make_q8_panels;
        switch (int8_path()) {
            case Int8Path::kAvx512Vnni:
                int8_panels = {groups_convert, groups_split, groups_run};
                break;
            case Int8Path::kAvxVnni:
                int8_panels = {rows_convert, row_panel_split, row_panel_run<VnniPanels>};
                break;
            case Int8Path::kAvx2:
                int8_panels = {rows_convert, row_panel_split, row_panel_run<Avx2Panels>};
                q8_bytes = s8_panel_bytes, q8_copy = make_s8_panels;
                break;
            case Int8Path::kNeonDot:
                int8_panels = {rows_convert, row_panel_split, row_panel_run<NeonDotPanels>};
                q8_bytes = s8_panel_bytes, q8_copy = make_s8_panels;
                break;
            case Int8Path::kTile:
                break;
        }
        const bool int8_copy = int8_panels.run != nullptr;
        const Product f32 = {nullptr, f32_split, f32_run};
        const Product half16 = {nullptr, half_split, half_run};
        const Product bf16_pairs = {bf16_convert, bf16_split, bf16_run};
        const Product tiles = {rows_convert, tile_split, tile_run};
        r.attention_width = avx512 ? 16 : avx2 ? 8 : neon ? 4 : 1;
        r.attention_bf16 = bf16_dot;
        r.f32 = row("f32", false, nullptr, nullptr, true, false, f32);
        // f16/bf16: 16-bit panels where a kernel reads them (AVX2, NEON), else widened to f32.
        const bool half = avx2 || neon;
        r.f16 = half ? row("f16", false, half_panel_bytes, make_half_panels, false, false, half16)
                     : row("f16", false, nullptr, nullptr, true, false, f32);
        r.bf16 =
            bf16_dot
                ? row("bf16", false, bf16_panel_bytes, make_bf16_panels, false, true, bf16_pairs)
            : half ? row("bf16", false, half_panel_bytes, make_half_panels, false, false, half16)
                   : row("bf16", false, nullptr, nullptr, true, false, f32);
        r.q8_0 = int8_copy ? row("q8_0", true, q8_bytes, q8_copy, false, true, int8_panels)
                           : row("q8_0", true, nullptr, nullptr, false, true, tiles);
        r.q4_0 = int8_copy
                     ? row("q4_0", true, q4_panel_bytes, make_q4_panels, false, true, int8_panels)
                     : row("q4_0", true, nullptr, nullptr, false, true, tiles);
        // q4_k is never read as stored: the panels, or the tiles' sub-block rows.
        r.q4_k = int8_copy
                     ? row("q4_k", true, q4k_panel_bytes, make_q4k_panels, false, true, int8_panels)
                     : row("q4_k", true, q4k_row_bytes, make_q4k_rows, false, true, tiles);
        r.silu_mul = avx512 ? ops_detail::silu_mul_avx512
                     : avx2 ? ops_detail::silu_mul_avx2
                            : ops_detail::silu_mul_generic;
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

bool attention_bf16_lanes() {
    return table().attention_bf16;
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

ProductTask ProductSplit::task(int t, int M) const {
    ProductTask r;
    r.p = t % groups * per;
    r.np = std::min(per, panels - r.p);
    r.m0 = t / groups * chunk;
    r.rows = std::min(chunk, M - r.m0);
    return r;
}

SiluMulFn silu_mul_kernel() {
    return table().silu_mul;
}

namespace {
// w's row of the table, checked as every product needs: the loader admits no other types, and the
// session sizes act_q for its largest product.
const WeightKernels &checked(const WeightMatrix &w, int M, const Exec &ex) {
    const WeightKernels *k = weight_kernels(w.type);
    if (!k) __builtin_trap();
    if (k->converts_activations && activation_scratch_bytes(M, w.cols) > ex.act_q_bytes)
        __builtin_trap();
    return *k;
}
// Whether one conversion of x serves both matrices' kernels (WeightKernels::convert).
bool same_conversion(const WeightMatrix &a, const WeightMatrix &b) {
    return a.type == b.type && a.cols == b.cols && (a.packed == nullptr) == (b.packed == nullptr) &&
           (a.packed_q == nullptr) == (b.packed_q == nullptr);
}
}  // namespace

void matmul(float *y, const float *x, const WeightMatrix &w, const float *bias, int M, Exec &ex) {
    if (M <= 0 || w.rows <= 0) return;
    const WeightKernels &k = checked(w, M, ex);
    if (k.convert) k.convert(x, w, M, ex);
    const ProductSplit s = k.split(w, M, ex.pool.size());
    ex.pool.parallel_for(s.tasks(), [&](int t, int) { k.run(y, x, w, bias, M, s.task(t, M), ex); });
}

void matmul_shared_x(const MatmulOut *outs, int n, const float *x, int M, Exec &ex) {
    constexpr int kMost = 4;
    if (n <= 0) return;
    bool shared = n <= kMost;
    for (int i = 1; i < n && shared; ++i) shared = same_conversion(*outs[0].w, *outs[i].w);
    if (!shared || M <= 0) {
        for (int i = 0; i < n; ++i) matmul(outs[i].y, x, *outs[i].w, outs[i].bias, M, ex);
        return;
    }
    const WeightKernels &k = checked(*outs[0].w, M, ex);
    ProductSplit split[kMost];
    int first[kMost + 1] = {0};  // the products' tasks, one after another
    for (int i = 0; i < n; ++i) {
        split[i] = outs[i].w->rows > 0 ? k.split(*outs[i].w, M, ex.pool.size()) : ProductSplit{};
        first[i + 1] = first[i] + split[i].tasks();
    }
    if (k.convert) k.convert(x, *outs[0].w, M, ex);
    ex.pool.parallel_for(first[n], [&](int t, int) {
        int i = 0;
        while (t >= first[i + 1]) ++i;
        const MatmulOut &o = outs[i];
        k.run(o.y, x, *o.w, o.bias, M, split[i].task(t - first[i], M), ex);
    });
}

void matmul_swiglu(float *gate, float *up, const float *x, const WeightMatrix &w_gate,
                   const WeightMatrix &w_up, int M, Exec &ex) {
    const int N = w_gate.rows;
    if (M <= 0 || N <= 0) return;
    if (!same_conversion(w_gate, w_up) || w_up.rows != N) {
        matmul(gate, x, w_gate, nullptr, M, ex);
        matmul(up, x, w_up, nullptr, M, ex);
        silu_mul_inplace(gate, up, size_t(M) * N, ex.pool);
        return;
    }
    const WeightKernels &k = checked(w_gate, M, ex);
    const SiluMulFn silu_mul = silu_mul_kernel();
    if (k.convert) k.convert(x, w_gate, M, ex);
    // w_up's too: the same type, shape and copy.
    const ProductSplit s = k.split(w_gate, M, ex.pool.size());
    ex.pool.parallel_for(s.tasks(), [&](int i, int) {
        const ProductTask t = s.task(i, M);
        k.run(gate, x, w_gate, nullptr, M, t, ex);
        k.run(up, x, w_up, nullptr, M, t, ex);
        const int n0 = t.p * kTileCols, n1 = std::min(N, (t.p + t.np) * kTileCols);
        for (int m = t.m0; m < t.m0 + t.rows; ++m)
            silu_mul(gate + size_t(m) * N + n0, up + size_t(m) * N + n0, size_t(n1 - n0));
    });
}

}  // namespace bh07
