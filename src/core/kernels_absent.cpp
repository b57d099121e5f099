// Stand-ins for the kernels of another architecture, or of a build without them
// (BH07_AVX2_KERNELS=OFF). They are never called: cpu_has_avx2_fma(), cpu_has_avx_vnni(),
// cpu_has_avx512*() and cpu_has_neon*() are false in such a build, and every caller asks first.
#include <cstdlib>

#include "core/attention.h"
#include "core/gemm.h"
#include "core/ops.h"
#include "core/quant.h"

namespace bh07 {

#if !defined(BH07_HAVE_AVX2_TU)
// The portable kernel computes the same thing (the kernel tests compare the two everywhere).
void gemm_detail::panel_avx2(float *y, const float *x, const float *packed, const float *bias,
                             int M, int N, int K, int p, int np) {
    panel_generic(y, x, packed, bias, M, N, K, p, np);
}
void gemm_detail::panel_half_avx2(float *, const float *, const uint16_t *, bool, const float *,
                                  int, int, int, int, int) {
    std::abort();
}
void ops_detail::silu_mul_avx2(float *, const float *, size_t) {
    std::abort();
}
void quant_detail::qgemm_panel_avx2(float *, const ActRows &, const PanelBlockS8 *, const float *,
                                    int, int, int) {
    std::abort();
}
void quant_detail::qgemm_panel_avx2(float *, const ActRows &, const PanelBlockQ4 *, const float *,
                                    int, int, int) {
    std::abort();
}
void quant_detail::qgemm_panel_avx2(float *, const ActRows &, const PanelBlockQ4K *, const float *,
                                    int, int, int) {
    std::abort();
}
#endif

#if !defined(BH07_HAVE_VNNI_TU)
void quant_detail::qgemm_panel_avxvnni(float *, const ActRows &, const PanelBlockQ8 *,
                                       const float *, int, int, int) {
    std::abort();
}
void quant_detail::qgemm_panel_avxvnni(float *, const ActRows &, const PanelBlockQ4 *,
                                       const float *, int, int, int) {
    std::abort();
}
void quant_detail::qgemm_panel_avxvnni(float *, const ActRows &, const PanelBlockQ4K *,
                                       const float *, int, int, int) {
    std::abort();
}
#endif

#if !defined(BH07_HAVE_AVX512_TU)
void ops_detail::silu_mul_avx512(float *, const float *, size_t) {
    std::abort();
}
void gemm_detail::panel_avx512(float *, const float *, const float *, const float *, int, int, int,
                               int, int) {
    std::abort();
}
void gemm_detail::panel_half_avx512(float *, const float *, const uint16_t *, bool, const float *,
                                    int, int, int, int, int) {
    std::abort();
}
void quant_detail::qgemm_panel_avx512vnni(float *, const ActGroups &, const PanelBlockQ8 *,
                                          const float *, int, int, int, int) {
    std::abort();
}
void quant_detail::qgemm_panel_avx512vnni(float *, const ActGroups &, const PanelBlockQ4 *,
                                          const float *, int, int, int, int) {
    std::abort();
}
void quant_detail::qgemm_panel_avx512vnni(float *, const ActGroups &, const PanelBlockQ4K *,
                                          const float *, int, int, int, int) {
    std::abort();
}
void attention_detail::scores_avx512(float *, const float *, const float *, size_t, const int32_t *,
                                     int, int, float) {
    std::abort();
}
void attention_detail::weighted_sum_avx512(float *, const float *, const float *, size_t,
                                           const int32_t *, int, int) {
    std::abort();
}
void attention_detail::softmax_avx512(float *, int) {
    std::abort();
}
void attention_detail::scores_pair_avx512(float *, float *, const float *, const float *,
                                          const float *, size_t, const int32_t *, int, int, float) {
    std::abort();
}
void attention_detail::weighted_sum_pair_avx512(float *, float *, const float *, const float *,
                                                const float *, size_t, const int32_t *, int, int) {
    std::abort();
}
void attention_detail::scores_quad_avx512(float *const *, const float *const *, const float *,
                                          size_t, const int32_t *, int, int, float) {
    std::abort();
}
void attention_detail::weighted_sum_quad_avx512(float *const *, const float *const *, const float *,
                                                size_t, const int32_t *, int, int) {
    std::abort();
}
bool attention_detail::lane_scores_compiled(int) {
    return false;
}
void attention_detail::lane_scores_avx512(float *, const float *, const float *, int, float,
                                          const float *) {
    std::abort();
}
void attention_detail::lane_softmax_avx512(float *, const uint16_t *, int) {
    std::abort();
}
void attention_detail::lane_gather_avx512(float *, const float *const *, int, int) {
    std::abort();
}
void attention_detail::lane_scatter_avx512(float *const *, int, const float *, int) {
    std::abort();
}
void attention_detail::lane_weighted_sum_avx512(float *, const float *, const float *,
                                                const uint16_t *, int, int, const float *, int) {
    std::abort();
}
void attention_detail::lane_queries_bf16(uint16_t *, const float *, int) {
    std::abort();
}
void attention_detail::lane_scores_bf16(float *, const uint16_t *, const uint16_t *, int, float,
                                        const uint16_t *) {
    std::abort();
}
void attention_detail::lane_pairs_bf16(uint16_t *, const float *, const uint16_t *, int) {
    std::abort();
}
void attention_detail::lane_weighted_sum_bf16(float *, const uint16_t *, const uint16_t *,
                                              const uint16_t *, int, int, const uint16_t *, int) {
    std::abort();
}
void gemm_detail::convert_row_bf16(const float *, int, uint16_t *) {
    std::abort();
}
void gemm_detail::panel_avx512bf16(float *, const uint16_t *, const uint16_t *, const float *, int,
                                   int, int, int) {
    std::abort();
}
#endif

#if !defined(BH07_HAVE_NEON_TU)
void gemm_detail::panel_neon(float *, const float *, const float *, const float *, int, int, int,
                             int, int) {
    std::abort();
}
void gemm_detail::panel_half_neon(float *, const float *, const uint16_t *, bool, const float *,
                                  int, int, int, int, int) {
    std::abort();
}
void attention_detail::scores_neon(float *, const float *, const float *, size_t, const int32_t *,
                                   int, int, float) {
    std::abort();
}
void attention_detail::weighted_sum_neon(float *, const float *, const float *, size_t,
                                         const int32_t *, int, int) {
    std::abort();
}
void attention_detail::scores_pair_neon(float *, float *, const float *, const float *,
                                        const float *, size_t, const int32_t *, int, int, float) {
    std::abort();
}
void attention_detail::weighted_sum_pair_neon(float *, float *, const float *, const float *,
                                              const float *, size_t, const int32_t *, int, int) {
    std::abort();
}
void attention_detail::softmax_neon(float *, int) {
    std::abort();
}
#endif

#if !defined(BH07_HAVE_DOTPROD_TU)
void quant_detail::qgemm_panel_neon_dot(float *, const ActRows &, const PanelBlockS8 *,
                                        const float *, int, int, int) {
    std::abort();
}
void quant_detail::qgemm_panel_neon_dot(float *, const ActRows &, const PanelBlockQ4 *,
                                        const float *, int, int, int) {
    std::abort();
}
void quant_detail::qgemm_panel_neon_dot(float *, const ActRows &, const PanelBlockQ4K *,
                                        const float *, int, int, int) {
    std::abort();
}
#endif

}  // namespace bh07
