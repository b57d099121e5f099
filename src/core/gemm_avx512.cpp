// AVX-512 f32 panel kernel (compiled with the AVX-512 flags; called only when use_avx512()),
// reading f32 panels, or f16/bf16 panels widened to f32 as they are loaded.
//
// Shapes: x [M, K] row-major, panels [P][K][16] (gemm.h), y [M, N]. One call computes the 32
// columns of two neighbouring panels (the table gives f32 products two panels per task here).
//
// Register block: 14 rows x 2 panels = 28 zmm accumulators and 2 weight vectors; a k step is two
// weight loads and 14 broadcasts for 28 FMAs, so the FMA units, not the load ports, set the pace
// (the 12 x 16 block before needed 13 loads per 12 FMAs). Measured on a Zen 5 EPYC, M = 600:
// 0.64-0.69 of the zmm FMA ceiling before, 0.79-0.88 after. Slicing k so that the panels' slice
// stays in L1 (192 or 384 deep, partial sums kept in y) made it slower there, 0.57-0.77: the
// panels stream well from L2, and the loop is simpler without it.
// Each output is the one FMA chain in k order of the AVX2 kernel, bias added last: the two give
// the same bits (the kernel tests compare them).
#include <cstddef>

#include "core/gemm.h"

#if defined(BH07_HAVE_AVX512_TU)
#include "core/avx512_intrin.h"

namespace bh07::gemm_detail {

namespace {

constexpr int kPanel = 16, kMr = 14;

struct F32Panel {
    const float *w;
    __m512 at(int k) const { return _mm512_loadu_ps(w + size_t(k) * kPanel); }
};
struct F16Panel {
    const uint16_t *w;
    __m512 at(int k) const {
        return _mm512_cvtph_ps(
            _mm256_loadu_si256(reinterpret_cast<const __m256i *>(w + size_t(k) * kPanel)));
    }
};
struct BF16Panel {
    const uint16_t *w;
    __m512 at(int k) const {  // bf16 is the top half of an f32: widening is a shift
        const __m256i h =
            _mm256_loadu_si256(reinterpret_cast<const __m256i *>(w + size_t(k) * kPanel));
        return _mm512_castsi512_ps(_mm512_slli_epi32(_mm512_cvtepu16_epi32(h), 16));
    }
};

// Where the 16 columns of one panel go.
struct Cols {
    int n0;          // first output column
    __mmask16 mask;  // the columns that exist (a last panel may be partial)
};

// MR rows x NP panels, all of k.
template <int MR, int NP, class Panel>
void block(float *y, const float *x, const Panel *panel, const Cols *cols, const float *bias, int N,
           int K) {
    __m512 acc[MR][NP];
#pragma GCC unroll 14
    for (int r = 0; r < MR; ++r)
#pragma GCC unroll 2
        for (int q = 0; q < NP; ++q) acc[r][q] = _mm512_setzero_ps();
    for (int k = 0; k < K; ++k) {
        __m512 b[NP];
#pragma GCC unroll 2
        for (int q = 0; q < NP; ++q) b[q] = panel[q].at(k);
#pragma GCC unroll 14
        for (int r = 0; r < MR; ++r) {
            const __m512 a = _mm512_set1_ps(x[size_t(r) * K + k]);
#pragma GCC unroll 2
            for (int q = 0; q < NP; ++q) acc[r][q] = _mm512_fmadd_ps(a, b[q], acc[r][q]);
        }
    }
#pragma GCC unroll 14
    for (int r = 0; r < MR; ++r)
#pragma GCC unroll 2
        for (int q = 0; q < NP; ++q) {
            __m512 v = acc[r][q];
            if (bias) v = _mm512_add_ps(v, _mm512_maskz_loadu_ps(cols[q].mask, bias + cols[q].n0));
            _mm512_mask_storeu_ps(y + size_t(r) * N + cols[q].n0, cols[q].mask, v);
        }
}

// The last `left` rows (< kMr) as one block of that many.
template <int MR, int NP, class Panel>
void tail(int left, float *y, const float *x, const Panel *panel, const Cols *cols,
          const float *bias, int N, int K) {
    if (left == MR) return block<MR, NP>(y, x, panel, cols, bias, N, K);
    if constexpr (MR > 1) tail<MR - 1, NP>(left, y, x, panel, cols, bias, N, K);
}

template <int NP, class Panel>
void rows(float *y, const float *x, const Panel *panel, const Cols *cols, const float *bias, int M,
          int N, int K) {
    int m = 0;
    for (; m + kMr <= M; m += kMr)
        block<kMr, NP>(y + size_t(m) * N, x + size_t(m) * K, panel, cols, bias, N, K);
    if (m < M)
        tail<kMr - 1, NP>(M - m, y + size_t(m) * N, x + size_t(m) * K, panel, cols, bias, N, K);
}

// Panels p .. p + np - 1 (np 1 or 2) of y, from panels of element type T read through Panel.
template <class Panel, class T>
void panels(float *y, const float *x, const T *packed, const float *bias, int M, int N, int K,
            int p, int np) {
    Panel pan[2];
    Cols cols[2];
    for (int q = 0; q < np; ++q) {
        pan[q] = Panel{packed + size_t(p + q) * K * kPanel};
        const int n0 = (p + q) * kPanel, ncols = N - n0 < kPanel ? N - n0 : kPanel;
        cols[q] = {n0, __mmask16((1u << ncols) - 1u)};
    }
    if (np == 2)
        rows<2>(y, x, pan, cols, bias, M, N, K);
    else
        rows<1>(y, x, pan, cols, bias, M, N, K);
}

}  // namespace

void panel_avx512(float *y, const float *x, const float *packed, const float *bias, int M, int N,
                  int K, int p, int np) {
    panels<F32Panel>(y, x, packed, bias, M, N, K, p, np);
}

void panel_half_avx512(float *y, const float *x, const uint16_t *packed, bool bf16,
                       const float *bias, int M, int N, int K, int p, int np) {
    if (bf16)
        panels<BF16Panel>(y, x, packed, bias, M, N, K, p, np);
    else
        panels<F16Panel>(y, x, packed, bias, M, N, K, p, np);
}

}  // namespace bh07::gemm_detail
#endif  // BH07_HAVE_AVX512_TU (kernels_absent.cpp stands in without it)
