#include "core/attention.h"

#include <cmath>
#include <cstring>

#include "core/block_mask.h"
#include "core/gemm.h"
#include "core/thread_pool.h"

namespace bh07 {

namespace attention_detail {

// scores[j] = scale * <q, k row keys[j]>, rows of stride ks.
void scores_generic(float *scores, const float *q, const float *k, size_t ks, const int32_t *keys,
                    int n, int head_dim, float scale) {
    for (int j = 0; j < n; ++j) {
        const float *kr = k + size_t(keys[j]) * ks;
        float s[8] = {};
        int i = 0;
        for (; i + 8 <= head_dim; i += 8)
            for (int l = 0; l < 8; ++l) s[l] += q[i + l] * kr[i + l];
        float r = ((s[0] + s[1]) + (s[2] + s[3])) + ((s[4] + s[5]) + (s[6] + s[7]));
        for (; i < head_dim; ++i) r += q[i] * kr[i];
        scores[j] = r * scale;
    }
}

// out = sum_j p[j] * v row keys[j], rows of stride vs.
void weighted_sum_generic(float *out, const float *p, const float *v, size_t vs,
                          const int32_t *keys, int n, int head_dim) {
    for (int d = 0; d < head_dim; ++d) out[d] = 0.0f;
    for (int j = 0; j < n; ++j) {
        const float *vr = v + size_t(keys[j]) * vs;
        for (int d = 0; d < head_dim; ++d) out[d] += p[j] * vr[d];
    }
}

// Max-subtracted, std::exp, summed in key order.
void softmax_generic(float *scores, int n) {
    float mx = -INFINITY;
    for (int j = 0; j < n; ++j) mx = scores[j] > mx ? scores[j] : mx;
    float sum = 0.0f;
    for (int j = 0; j < n; ++j) {
        scores[j] = std::exp(scores[j] - mx);
        sum += scores[j];
    }
    const float inv = n > 0 ? 1.0f / sum : 0.0f;
    for (int j = 0; j < n; ++j) scores[j] *= inv;
}

}  // namespace attention_detail

namespace {

struct RowKernels {
    decltype(&attention_detail::scores_generic) scores;
    decltype(&attention_detail::weighted_sum_generic) weighted_sum;
    decltype(&attention_detail::softmax_generic) softmax;
    // Two queries over the same keys, the single kernels' bits (nullptr: none on this path).
    decltype(&attention_detail::scores_pair_avx512) scores_pair;
    decltype(&attention_detail::weighted_sum_pair_avx512) weighted_sum_pair;
};
// The widest kernels the table's width (core/gemm.h) allows for this head size.
RowKernels row_kernels(int head_dim) {
    using namespace attention_detail;
    const int width = attention_row_width();
    if (width >= 16 && head_dim % 16 == 0)
        return {scores_avx512, weighted_sum_avx512, softmax_avx512, scores_pair_avx512,
                weighted_sum_pair_avx512};
    // The softmax depends on the path only (not on head_dim).
    const auto softmax = width >= 16 ? softmax_avx512 : width >= 8 ? softmax_avx2 : softmax_generic;
    if (width >= 8 && head_dim % 8 == 0)
        return {scores_avx2, weighted_sum_avx2, softmax, nullptr, nullptr};
    return {scores_generic, weighted_sum_generic, softmax, nullptr, nullptr};
}

// out_h = sum_j softmax(scores)_j * v(key_j); keys[j] is a row index into v with stride vs.
void softmax_weighted_sum(const RowKernels &rk, float *out_h, float *scores, const int32_t *keys,
                          int n, const float *v, size_t vs, int head_dim) {
    rk.softmax(scores, n);
    rk.weighted_sum(out_h, scores, v, vs, keys, n, head_dim);
}

}  // namespace

size_t attention_scratch_floats(int n_keys) {
    return size_t(n_keys) * 3 + 16;  // two rows of scores (a head pair), then the keys (int32)
}

void masked_attention(float *out, const float *q, int n_q, const int32_t *q_slots,
                      const float *k_cache, const float *v_cache, int n_heads, int n_kv_heads,
                      int head_dim, const BlockMask &mask, const uint8_t *key_present,
                      float *scratch, size_t scratch_per_thread, ThreadPool &pool) {
    const int group = n_heads / n_kv_heads;
    const size_t qd = size_t(n_heads) * head_dim, kvd = size_t(n_kv_heads) * head_dim;
    const float scale = 1.0f / std::sqrt(float(head_dim));
    const int n_slots = mask.layout().n_slots, B = mask.block();
    const RowKernels rk = row_kernels(head_dim);
    pool.parallel_for(n_q, [&](int r, int thread) {
        float *scores = scratch + size_t(thread) * scratch_per_thread, *scores1 = scores + n_slots;
        int32_t *keys = reinterpret_cast<int32_t *>(scores + 2 * size_t(n_slots));
        const int qs = q_slots[r];
        const int qb = qs / B;
        // The visited keys are the same for every head: gather them once.
        int n = 0;
        for (int i = mask.col_begin(qb); i < mask.col_end(qb); ++i) {
            int k0 = mask.key_block(i) * B, k1 = k0 + B < n_slots ? k0 + B : n_slots;
            if (mask.kind(i) == BlockMask::kFull) {
                for (int k = k0; k < k1; ++k) keys[n++] = k;
            } else {
                for (int k = k0; k < k1; ++k)
                    if (key_present[k] && mask.allowed(qs, k)) keys[n++] = k;
            }
        }
        for (int h = 0; h < n_heads; ++h) {
            const float *qh = q + size_t(r) * qd + size_t(h) * head_dim;
            float *oh = out + size_t(r) * qd + size_t(h) * head_dim;
            const size_t koff = size_t(h / group) * head_dim;
            if (rk.scores_pair && h % group + 1 < group) {  // h and h + 1 share a kv head
                rk.scores_pair(scores, scores1, qh, qh + head_dim, k_cache + koff, kvd, keys, n,
                               head_dim, scale);
                rk.softmax(scores, n);
                rk.softmax(scores1, n);
                rk.weighted_sum_pair(oh, oh + head_dim, scores, scores1, v_cache + koff, kvd, keys,
                                     n, head_dim);
                ++h;
                continue;
            }
            rk.scores(scores, qh, k_cache + koff, kvd, keys, n, head_dim, scale);
            softmax_weighted_sum(rk, oh, scores, keys, n, v_cache + koff, kvd, head_dim);
        }
    });
}

void dense_attention(float *out, const float *qkv, int n, int n_heads, int head_dim, float *scratch,
                     size_t scratch_per_thread, ThreadPool &pool) {
    const size_t d = size_t(n_heads) * head_dim, row = 3 * d;
    const RowKernels rk = row_kernels(head_dim);
    const float scale = 1.0f / std::sqrt(float(head_dim));
    pool.parallel_for(n, [&](int r, int thread) {
        float *scores = scratch + size_t(thread) * scratch_per_thread;
        int32_t *keys = reinterpret_cast<int32_t *>(scores + n);
        for (int j = 0; j < n; ++j) keys[j] = j;
        for (int h = 0; h < n_heads; ++h) {
            const float *qh = qkv + size_t(r) * row + size_t(h) * head_dim;
            const float *kh = qkv + d + size_t(h) * head_dim;
            rk.scores(scores, qh, kh, row, keys, n, head_dim, scale);
            softmax_weighted_sum(rk, out + size_t(r) * d + size_t(h) * head_dim, scores, keys, n,
                                 qkv + 2 * d + size_t(h) * head_dim, row, head_dim);
        }
    });
}

}  // namespace bh07
