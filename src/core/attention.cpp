#include "core/attention.h"

#include <algorithm>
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
    // The softmax depends on the path only (not on head_dim).
    const auto softmax = width >= 16  ? softmax_avx512
                         : width >= 8 ? softmax_avx2
                         : width == 4 ? softmax_neon
                                      : softmax_generic;
    if (width == 4 && head_dim % 4 == 0)  // the NEON path
        return {scores_neon, weighted_sum_neon, softmax, scores_pair_neon, weighted_sum_pair_neon};
    if (width >= 16 && head_dim % 16 == 0)
        return {scores_avx512, weighted_sum_avx512, softmax, scores_pair_avx512,
                weighted_sum_pair_avx512};
    if (width >= 8 && head_dim % 8 == 0)
        return {scores_avx2, weighted_sum_avx2, softmax, scores_pair_avx2, weighted_sum_pair_avx2};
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
    return size_t(n_keys) * 2 + 16;  // one row of scores, then the keys (int32)
}

namespace {
// The keys query slot qs visits, into keys (at most n_slots); returns how many. They are the same
// for every head.
int gather_keys(const BlockMask &mask, const uint8_t *key_present, int qs, int32_t *keys) {
    const int n_slots = mask.layout().n_slots, B = mask.block(), qb = qs / B;
    int n = 0;
    for (int c = mask.col_begin(qb); c < mask.col_end(qb); ++c) {
        const int k0 = mask.key_block(c) * B, k1 = k0 + B < n_slots ? k0 + B : n_slots;
        if (mask.kind(c) == BlockMask::kFull) {
            for (int k = k0; k < k1; ++k) keys[n++] = k;
        } else {
            for (int k = k0; k < k1; ++k)
                if (key_present[k] && mask.allowed(qs, k)) keys[n++] = k;
        }
    }
    return n;
}

// Rows per masked-attention task at most: a task takes one kv head and up to this many query rows,
// so the head's keys, then its values, are read from memory once and from L2 for every other row.
// Fewer rows per task when that leaves threads without two tasks each (a 20-row denoising step
// over 8 kv heads on 16 threads); the grouping changes no output.
constexpr int kRowsPerTask = 16;
}  // namespace

size_t masked_attention_scratch_floats(int n_slots, int n_heads, int n_kv_heads) {
    const size_t group = size_t(n_heads / (n_kv_heads > 0 ? n_kv_heads : 1));
    // Per row of a task: its key list (int32) and the scores of the kv head's query heads.
    return size_t(kRowsPerTask) * size_t(n_slots) * (1 + group) + 16;
}

AttentionChunks attention_chunks(int n_q, int n_kv_heads, int threads) {
    const int want_tasks = 2 * std::max(1, threads);
    const int most = std::max(1, std::min(kRowsPerTask, n_q * n_kv_heads / want_tasks));
    // Spread evenly: 20 rows in chunks of at most 16 are two of 10, not 16 and 4 (with two
    // threads the tasks of the 16-row chunks all fell to one thread: 80 % of the work).
    AttentionChunks c;
    c.chunks = (n_q + most - 1) / most;
    c.per = c.chunks > 0 ? (n_q + c.chunks - 1) / c.chunks : 0;  // no rows: no chunks
    return c;
}

void masked_attention(float *out, const float *q, int n_q, const int32_t *q_slots,
                      const float *k_cache, const float *v_cache, int n_heads, int n_kv_heads,
                      int head_dim, const BlockMask &mask, const uint8_t *key_present,
                      float *scratch, size_t scratch_per_thread, ThreadPool &pool) {
    const int group = n_heads / n_kv_heads;
    const size_t qd = size_t(n_heads) * head_dim;
    const float scale = 1.0f / std::sqrt(float(head_dim));
    const int n_slots = mask.layout().n_slots;
    const size_t ks = size_t(head_dim);  // a head's keys are consecutive rows of the cache
    const size_t head_block = size_t(n_slots) * head_dim;
    const RowKernels rk = row_kernels(head_dim);
    const AttentionChunks split = attention_chunks(n_q, n_kv_heads, pool.size());
    const int chunks = split.chunks, per = split.per;
    // Task t: kv head t / chunks, rows [r0, r0 + rows) of chunk t % chunks. Every (row, head)
    // output is computed whole by one task with the same kernels as one row at a time: the
    // grouping changes no value, and the threads none either.
    pool.parallel_for(chunks * n_kv_heads, [&](int t, int thread) {
        const int g = t / chunks, r0 = t % chunks * per;
        const int rows = n_q - r0 < per ? n_q - r0 : per;
        float *base = scratch + size_t(thread) * scratch_per_thread;
        int32_t *keys = reinterpret_cast<int32_t *>(base);      // [rows][n_slots]
        float *scores = base + size_t(kRowsPerTask) * n_slots;  // [rows][group][n_slots]
        int n_keys[kRowsPerTask];
        for (int i = 0; i < rows; ++i)
            n_keys[i] = gather_keys(mask, key_present, q_slots[r0 + i], keys + size_t(i) * n_slots);
        const float *kg = k_cache + size_t(g) * head_block, *vg = v_cache + size_t(g) * head_block;
        auto row_scores = [&](int i, int j) { return scores + (size_t(i) * group + j) * n_slots; };
        auto q_of = [&](int i, int j) {
            return q + size_t(r0 + i) * qd + size_t(g * group + j) * head_dim;
        };
        // The scores and softmax of every row and head (the head's keys stay in L2)...
        for (int i = 0; i < rows; ++i) {
            const int32_t *kl = keys + size_t(i) * n_slots;
            const int n = n_keys[i];
            for (int j = 0; j < group; ++j) {
                if (rk.scores_pair && j + 1 < group) {  // two query heads of the kv head at once
                    rk.scores_pair(row_scores(i, j), row_scores(i, j + 1), q_of(i, j),
                                   q_of(i, j + 1), kg, ks, kl, n, head_dim, scale);
                    rk.softmax(row_scores(i, j), n);
                    rk.softmax(row_scores(i, j + 1), n);
                    ++j;
                    continue;
                }
                rk.scores(row_scores(i, j), q_of(i, j), kg, ks, kl, n, head_dim, scale);
                rk.softmax(row_scores(i, j), n);
            }
        }
        // ...then their weighted sums of the values (which then stay in L2).
        for (int i = 0; i < rows; ++i) {
            const int32_t *kl = keys + size_t(i) * n_slots;
            const int n = n_keys[i];
            float *o = out + size_t(r0 + i) * qd + size_t(g * group) * head_dim;
            for (int j = 0; j < group; ++j) {
                if (rk.weighted_sum_pair && j + 1 < group) {
                    rk.weighted_sum_pair(o + size_t(j) * head_dim, o + size_t(j + 1) * head_dim,
                                         row_scores(i, j), row_scores(i, j + 1), vg, ks, kl, n,
                                         head_dim);
                    ++j;
                    continue;
                }
                rk.weighted_sum(o + size_t(j) * head_dim, row_scores(i, j), vg, ks, kl, n,
                                head_dim);
            }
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
