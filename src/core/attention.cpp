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

// out += sum_j p[j] * v row keys[j], rows of stride vs.
void weighted_sum_generic(float *out, const float *p, const float *v, size_t vs,
                          const int32_t *keys, int n, int head_dim) {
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
    // Two or four queries over the same keys, the single kernels' bits (nullptr: none on this
    // path).
    decltype(&attention_detail::scores_pair_avx512) scores_pair;
    decltype(&attention_detail::weighted_sum_pair_avx512) weighted_sum_pair;
    decltype(&attention_detail::scores_quad_avx512) scores_quad = nullptr;
    decltype(&attention_detail::weighted_sum_quad_avx512) weighted_sum_quad = nullptr;
    // Masked attention's lane kernels (nullptr: it goes a row at a time).
    decltype(&attention_detail::lane_scores_avx512) lane_scores = nullptr;
    decltype(&attention_detail::lane_softmax_avx512) lane_softmax = nullptr;
    decltype(&attention_detail::lane_weighted_sum_avx512) lane_weighted_sum = nullptr;
    decltype(&attention_detail::lane_gather_avx512) lane_gather = nullptr;
    decltype(&attention_detail::lane_scatter_avx512) lane_scatter = nullptr;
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
    if (width >= 16 && head_dim % 16 == 0) {
        RowKernels rk = {scores_avx512,           weighted_sum_avx512,      softmax,
                         scores_pair_avx512,      weighted_sum_pair_avx512, scores_quad_avx512,
                         weighted_sum_quad_avx512};
        if (lane_scores_compiled(head_dim)) {
            rk.lane_scores = lane_scores_avx512;
            rk.lane_softmax = lane_softmax_avx512;
            rk.lane_weighted_sum = lane_weighted_sum_avx512;
            rk.lane_gather = lane_gather_avx512;
            rk.lane_scatter = lane_scatter_avx512;
        }
        return rk;
    }
    if (width >= 8 && head_dim % 8 == 0)
        return {scores_avx2, weighted_sum_avx2, softmax, scores_pair_avx2, weighted_sum_pair_avx2};
    return {scores_generic, weighted_sum_generic, softmax, nullptr, nullptr};
}

}  // namespace

size_t attention_scratch_floats(int n_keys) {
    return size_t(n_keys) * 5 + 16;  // four rows of scores, then the keys (int32)
}

namespace {
// Calls visit(k) for each key query slot qs sees, in slot order (the same for every head).
template <class Visit>
void each_key(const BlockMask &mask, const uint8_t *key_present, int qs, Visit &&visit) {
    const int n_slots = mask.layout().n_slots, B = mask.block(), qb = qs / B;
    for (int c = mask.col_begin(qb); c < mask.col_end(qb); ++c) {
        const int k0 = mask.key_block(c) * B, k1 = k0 + B < n_slots ? k0 + B : n_slots;
        if (mask.kind(c) == BlockMask::kFull) {
            for (int k = k0; k < k1; ++k) visit(k);
        } else {
            for (int k = k0; k < k1; ++k)
                if (key_present[k] && mask.allowed(qs, k)) visit(k);
        }
    }
}

// The keys query slot qs sees, into keys (at most n_slots); returns how many.
int gather_keys(const BlockMask &mask, const uint8_t *key_present, int qs, int32_t *keys) {
    int n = 0;
    each_key(mask, key_present, qs, [&](int k) { keys[n++] = k; });
    return n;
}

// Rows per masked-attention task at most: a task takes one kv head and up to this many query rows,
// so the head's keys, then its values, are read from memory once and from L2 for every other row.
// Fewer rows per task when that leaves threads without two tasks each (a 20-row denoising step
// over 8 kv heads on 16 threads); the grouping changes no output.
constexpr int kRowsPerTask = 16;
// A task walks the slots in spans whose key (then value) rows fill this many bytes, and gives
// every row and head its share of a span before the next: the span's rows are read from L2 once
// and from L1 for each other query, where one row at a time over all its keys read every K and V
// row from L2 once per row. Alone, this took one layer of a 20-row step over 557 keys (one
// thread, a Zen 5 EPYC) from 1.82 to 1.63 ms; the kernels' register use did the rest.
constexpr int kSpanBytes = 16384;
int span_slots(int head_dim) {
    return std::max(16, kSpanBytes / (4 * std::max(1, head_dim)));
}
// Asks the caches for rows [s0, s1) of a head's cache (rows of `stride` floats): a task does so for
// the span after the one it is on, so the next span comes from memory while this one is used. The
// denoising step reads the K/V cache from memory (the layers' weights push it out of L3): on one
// layer of a 20-row step over 557 keys, with the cache in memory, 2 threads, a Zen 5 EPYC, that
// took masked_attention from 804-833 to 730-741 us (in cache: 654 to 640 us).
void prefetch_bytes(const void *begin, const void *end) {
    for (const char *at = static_cast<const char *>(begin); at < end; at += 64)
        __builtin_prefetch(at);
}
void prefetch_rows(const float *rows, size_t stride, int s0, int s1) {
    if (s0 >= s1) return;  // past the last span: no pointer past the cache is made
    prefetch_bytes(rows + size_t(s0) * stride, rows + size_t(s1) * stride);
}
// Lane chunks per kv head at most for masked attention to fetch the head's key and value rows
// ahead. With few (a denoising step: 20 rows, 3), each row is read once or twice per call, from
// memory: the layers' weights push the cache out of L3. The lane kernels ask for the block or span
// after the next, a line per FMA group, so the requests are spread over the work (the same lines
// asked for at once at a span's start were mostly lost, and the step's attention took as long as
// with the slower pair kernels). With many (the prefix: 533 rows, 67), the rows come from cache
// and the requests only cost time (10 % of the prefix's attention).
constexpr int kFewChunks = 4;
}  // namespace

size_t masked_attention_scratch_floats(int n_slots, int n_heads, int n_kv_heads, int head_dim) {
    const size_t group = size_t(n_heads / (n_kv_heads > 0 ? n_kv_heads : 1));
    // A row at a time: per row of a task, its key list (int32) and the scores of the kv head's
    // query heads. In lanes: the scores [n_slots + 1][16], the queries and the outputs
    // [head_dim][16], and each slot's lane bits (uint16).
    const size_t rows = size_t(kRowsPerTask) * size_t(n_slots) * (1 + group) + 16;
    // (In bf16 the queries and the probabilities are laid out in place over their f32 forms.)
    const size_t lanes =
        16 * size_t(n_slots + 1) + 32 * size_t(head_dim) + size_t(n_slots) / 2 + 16;
    return std::max(rows, lanes);
}

namespace {
// n_q rows in chunks of at most `most`, spread evenly: 20 rows in chunks of at most 16 are two of
// 10, not 16 and 4 (with two threads the tasks of the 16-row chunks all fell to one thread: 80 %
// of the work).
AttentionChunks spread(int n_q, int most) {
    AttentionChunks c;
    c.chunks = (n_q + most - 1) / most;
    c.per = c.chunks > 0 ? (n_q + c.chunks - 1) / c.chunks : 0;  // no rows: no chunks
    return c;
}
}  // namespace

AttentionChunks attention_chunks(int n_q, int n_kv_heads, int threads) {
    const int want_tasks = 2 * std::max(1, threads);
    return spread(n_q, std::max(1, std::min(kRowsPerTask, n_q * n_kv_heads / want_tasks)));
}

namespace {
// The split where masked_attention runs in lanes: as many rows as fill 16 lanes with their group
// query heads (of one kv head), spread evenly.
AttentionChunks lane_chunks(int n_q, int group) {
    return spread(n_q, std::max(1, 16 / std::max(1, group)));
}

// A head's keys and values as the lane path reads them: f32 rows, or (bf16) key rows and value
// rows in slot pairs (mot.h's KvCache); one kv head's keys are k_block elements after the last's,
// its values v_block.
struct LaneCache {
    const float *k = nullptr, *v = nullptr;
    const uint16_t *k16 = nullptr, *v16 = nullptr;
    size_t k_block = 0, v_block = 0;
};

// masked_attention through the lane kernels. Task t: kv head t / chunks and the rows of chunk
// t % chunks, whose query heads fill up to 16 lanes (lane i * group + j: row i, head j). The task
// computes the scores of every 16-slot block in which one of its lanes has a key (the last block
// ends at the last slot), and a lane keeps only its own keys' (lane bits per slot): its results
// do not depend on the rows beside it, so the grouping and the threads change no value. In bf16
// the queries and the probabilities are rounded to bf16 as they are laid out in lanes, and the
// weighted sums go over slot pairs (a slot past n_slots, or without lanes, adds nothing).
template <bool kBf16>
void masked_attention_lanes(float *out, const float *q, int n_q, const int32_t *q_slots,
                            const LaneCache &c, int n_heads, int n_kv_heads, int head_dim,
                            const BlockMask &mask, const uint8_t *key_present, float *scratch,
                            size_t scratch_per_thread, ThreadPool &pool, const RowKernels &rk) {
    using namespace attention_detail;
    const int group = n_heads / n_kv_heads, n_slots = mask.layout().n_slots;
    const size_t qd = size_t(n_heads) * head_dim;
    const float scale = 1.0f / std::sqrt(float(head_dim));
    const AttentionChunks split = lane_chunks(n_q, group);
    const int chunks = split.chunks, per = split.per;
    // A span of value rows fills kSpanBytes (of 2-byte elements in bf16: twice the slots).
    const int span = kBf16 ? 2 * span_slots(head_dim) : span_slots(head_dim);
    const bool ahead = chunks <= kFewChunks;
    pool.parallel_for(chunks * n_kv_heads, [&](int t, int thread) {
        const int g = t / chunks, r0 = t % chunks * per, rows = std::min(per, n_q - r0);
        float *scores = scratch + size_t(thread) * scratch_per_thread;  // [n_slots + 1][16]
        float *qt = scores + 16 * size_t(n_slots + 1), *out_t = qt + 16 * size_t(head_dim);
        uint16_t *lanes = reinterpret_cast<uint16_t *>(out_t + 16 * size_t(head_dim));
        std::fill(lanes, lanes + n_slots + 1, uint16_t(0));  // + 1: a bf16 pair's last slot
        const float *q_rows[16];  // lane i * group + j: row r0 + i, query head g * group + j
        float *out_rows[16];
        for (int i = 0; i < rows; ++i) {
            const auto bits = uint16_t(((1u << group) - 1u) << (i * group));
            each_key(mask, key_present, q_slots[r0 + i], [&](int k) { lanes[k] |= bits; });
            for (int j = 0; j < group; ++j) {
                const size_t at = size_t(r0 + i) * qd + size_t(g * group + j) * head_dim;
                q_rows[i * group + j] = q + at;
                out_rows[i * group + j] = out + at;
            }
        }
        rk.lane_gather(qt, q_rows, rows * group, head_dim);
        // In place: qt's pair i is read from bytes [128 i, +128) and written at [64 i, +64).
        uint16_t *qt2 = reinterpret_cast<uint16_t *>(qt);
        if constexpr (kBf16) lane_queries_bf16(qt2, qt, head_dim);
        // Only the cache this path has (the other's pointers are null: no offset is applied).
        const float *kg = kBf16 ? nullptr : c.k + size_t(g) * c.k_block;
        const uint16_t *kg16 = kBf16 ? c.k16 + size_t(g) * c.k_block : nullptr;
        if (ahead) {
            if constexpr (kBf16)
                prefetch_bytes(kg16, kg16 + size_t(std::min(n_slots, 32)) * head_dim);
            else
                prefetch_bytes(kg, kg + size_t(std::min(n_slots, 32)) * head_dim);
        }
        for (int b0 = 0; b0 < n_slots; b0 += 16) {
            const int b1 = std::min(n_slots, b0 + 16);
            if (std::all_of(lanes + b0, lanes + b1, [](uint16_t b) { return b == 0; })) continue;
            const int s0 = std::min(b0, n_slots - 16);       // n_slots >= 16 (masked_attention)
            const bool whole = ahead && b0 + 48 <= n_slots;  // the block two on, inside the cache
            const size_t at = size_t(s0) * head_dim, next = size_t(b0 + 32) * head_dim;
            if constexpr (kBf16)
                lane_scores_bf16(scores + 16 * size_t(s0), qt2, kg16 + at, head_dim, scale,
                                 whole ? kg16 + next : nullptr);
            else
                rk.lane_scores(scores + 16 * size_t(s0), qt, kg + at, head_dim, scale,
                               whole ? kg + next : nullptr);
        }
        rk.lane_softmax(scores, lanes, n_slots);
        std::fill(out_t, out_t + 16 * size_t(head_dim), 0.0f);
        if constexpr (kBf16) {
            // Slot pairs: pair i holds slots 2i, 2i + 1 (the last pair's second may be the pad).
            const int pairs = (n_slots + 1) / 2, span_pairs = span / 2;
            uint16_t *p2 = reinterpret_cast<uint16_t *>(scores);
            lane_pairs_bf16(p2, scores, lanes, pairs);
            const uint16_t *vg = c.v16 + size_t(g) * c.v_block;  // [pairs][head_dim][2]
            const size_t pair_elems = 2 * size_t(head_dim);
            if (ahead) prefetch_bytes(vg, vg + size_t(std::min(pairs, span_pairs)) * pair_elems);
            for (int i0 = 0; i0 < pairs; i0 += span_pairs) {
                const int n = std::min(span_pairs, pairs - i0),
                          a0 = std::min(pairs, i0 + span_pairs);
                const int a1 = ahead ? std::min(pairs, i0 + 2 * span_pairs) : a0;
                lane_weighted_sum_bf16(out_t, p2 + 32 * size_t(i0), vg + size_t(i0) * pair_elems,
                                       lanes + 2 * i0, n, head_dim, vg + size_t(a0) * pair_elems,
                                       a1 - a0);
            }
        } else {
            const float *vg = c.v + size_t(g) * c.v_block;
            if (ahead) prefetch_bytes(vg, vg + size_t(std::min(n_slots, span)) * head_dim);
            for (int s0 = 0; s0 < n_slots; s0 += span) {  // a span of value rows stays in L1
                const int n = std::min(span, n_slots - s0), a0 = std::min(n_slots, s0 + span);
                const int a1 = ahead ? std::min(n_slots, s0 + 2 * span) : a0;
                rk.lane_weighted_sum(out_t, scores + 16 * size_t(s0), vg + size_t(s0) * head_dim,
                                     lanes + s0, n, head_dim, vg + size_t(a0) * head_dim, a1 - a0);
            }
        }
        rk.lane_scatter(out_rows, rows * group, out_t, head_dim);
    });
}
}  // namespace

bool lane_attention_fits(int n_heads, int n_kv_heads, int head_dim, int n_slots) {
    return row_kernels(head_dim).lane_scores && n_kv_heads > 0 && n_heads / n_kv_heads <= 16 &&
           n_slots >= 16;
}

bool bf16_attention_available(int n_heads, int n_kv_heads, int head_dim, int n_slots) {
    return attention_bf16_lanes() && lane_attention_fits(n_heads, n_kv_heads, head_dim, n_slots);
}

void masked_attention_bf16(float *out, const float *q, int n_q, const int32_t *q_slots,
                           const uint16_t *k_cache, const uint16_t *v_pairs, int n_heads,
                           int n_kv_heads, int head_dim, const BlockMask &mask,
                           const uint8_t *key_present, float *scratch, size_t scratch_per_thread,
                           ThreadPool &pool) {
    const int n_slots = mask.layout().n_slots;
    LaneCache c;
    c.k16 = k_cache, c.v16 = v_pairs;
    c.k_block = size_t(n_slots) * head_dim;
    c.v_block = size_t((n_slots + 1) / 2) * 2 * head_dim;
    masked_attention_lanes<true>(out, q, n_q, q_slots, c, n_heads, n_kv_heads, head_dim, mask,
                                 key_present, scratch, scratch_per_thread, pool,
                                 row_kernels(head_dim));
}

void masked_attention(float *out, const float *q, int n_q, const int32_t *q_slots,
                      const float *k_cache, const float *v_cache, int n_heads, int n_kv_heads,
                      int head_dim, const BlockMask &mask, const uint8_t *key_present,
                      float *scratch, size_t scratch_per_thread, ThreadPool &pool) {
    const int group = n_heads / n_kv_heads;
    const RowKernels rk = row_kernels(head_dim);
    if (lane_attention_fits(n_heads, n_kv_heads, head_dim, mask.layout().n_slots)) {
        LaneCache c;
        c.k = k_cache, c.v = v_cache;
        c.k_block = c.v_block = size_t(mask.layout().n_slots) * head_dim;
        return masked_attention_lanes<false>(out, q, n_q, q_slots, c, n_heads, n_kv_heads, head_dim,
                                             mask, key_present, scratch, scratch_per_thread, pool,
                                             rk);
    }
    const size_t qd = size_t(n_heads) * head_dim;
    const float scale = 1.0f / std::sqrt(float(head_dim));
    const int n_slots = mask.layout().n_slots;
    const size_t ks = size_t(head_dim);  // a head's keys are consecutive rows of the cache
    const size_t head_block = size_t(n_slots) * head_dim;
    const AttentionChunks split = attention_chunks(n_q, n_kv_heads, pool.size());
    const int chunks = split.chunks, per = split.per, span = span_slots(head_dim);
    // Task t: kv head t / chunks, rows [r0, r0 + rows) of chunk t % chunks. Every (row, head)
    // output is computed whole by one task, over the same spans of its key list (spans are fixed
    // slot ranges, so they depend on neither the rows beside it nor the threads): the grouping
    // changes no value, and the threads none either.
    pool.parallel_for(chunks * n_kv_heads, [&](int t, int thread) {
        const int g = t / chunks, r0 = t % chunks * per;
        const int rows = n_q - r0 < per ? n_q - r0 : per;
        float *base = scratch + size_t(thread) * scratch_per_thread;
        int32_t *keys = reinterpret_cast<int32_t *>(base);      // [rows][n_slots]
        float *scores = base + size_t(kRowsPerTask) * n_slots;  // [rows][group][n_slots]
        int n_keys[kRowsPerTask], at[kRowsPerTask];
        for (int i = 0; i < rows; ++i)
            n_keys[i] = gather_keys(mask, key_present, q_slots[r0 + i], keys + size_t(i) * n_slots);
        const float *kg = k_cache + size_t(g) * head_block, *vg = v_cache + size_t(g) * head_block;
        auto row_scores = [&](int i, int j) { return scores + (size_t(i) * group + j) * n_slots; };
        auto q_of = [&](int i, int j) {
            return q + size_t(r0 + i) * qd + size_t(g * group + j) * head_dim;
        };
        auto out_of = [&](int i, int j) {
            return out + size_t(r0 + i) * qd + size_t(g * group + j) * head_dim;
        };
        // Calls visit(i, c, keys, n) for each row i and span, in slot order: the row's n keys in
        // the span, at positions [c, c + n) of its list (which is in slot order).
        auto each_span = [&](const float *cache, auto &&visit) {
            for (int i = 0; i < rows; ++i) at[i] = 0;
            for (int s0 = 0; s0 < n_slots; s0 += span) {
                prefetch_rows(cache, ks, s0 + span, std::min(n_slots, s0 + 2 * span));
                for (int i = 0; i < rows; ++i) {
                    const int32_t *kl = keys + size_t(i) * n_slots;
                    const int c = at[i];
                    const int e = int(std::lower_bound(kl + c, kl + n_keys[i], s0 + span) - kl);
                    if (e > c) visit(i, c, kl + c, e - c);
                    at[i] = e;
                }
            }
        };
        // The scores of every row and head, span by span...
        each_span(kg, [&](int i, int c, const int32_t *kl, int n) {
            for (int j = 0; j < group; ++j) {
                if (rk.scores_pair && j + 1 < group) {  // two query heads of the kv head
                    rk.scores_pair(row_scores(i, j) + c, row_scores(i, j + 1) + c, q_of(i, j),
                                   q_of(i, j + 1), kg, ks, kl, n, head_dim, scale);
                    ++j;
                    continue;
                }
                rk.scores(row_scores(i, j) + c, q_of(i, j), kg, ks, kl, n, head_dim, scale);
            }
        });
        for (int i = 0; i < rows; ++i)
            for (int j = 0; j < group; ++j) rk.softmax(row_scores(i, j), n_keys[i]);
        // ...then their weighted sums of the values, span by span, each added to the last (the
        // kernels add to out; a row without keys keeps the zeros).
        for (int i = 0; i < rows; ++i)
            std::fill(out_of(i, 0), out_of(i, 0) + size_t(group) * head_dim, 0.0f);
        each_span(vg, [&](int i, int c, const int32_t *kl, int n) {
            for (int j = 0; j < group; ++j) {
                if (rk.weighted_sum_pair && j + 1 < group) {
                    rk.weighted_sum_pair(out_of(i, j), out_of(i, j + 1), row_scores(i, j) + c,
                                         row_scores(i, j + 1) + c, vg, ks, kl, n, head_dim);
                    ++j;
                    continue;
                }
                rk.weighted_sum(out_of(i, j), row_scores(i, j) + c, vg, ks, kl, n, head_dim);
            }
        });
    });
}

void dense_attention(float *out, const float *qkv, int n, int n_heads, int head_dim, float *scratch,
                     size_t scratch_per_thread, ThreadPool &pool) {
    const size_t d = size_t(n_heads) * head_dim, row = 3 * d;
    const RowKernels rk = row_kernels(head_dim);
    const float scale = 1.0f / std::sqrt(float(head_dim));
    // Every row sees every key, so rows go through the quad or pair kernels together (each K and
    // V load feeds all of them; those kernels give the single ones' bits, so the grouping changes
    // no output). Task t: rows [per t, per t + per), the last task the rest.
    const int per = rk.scores_quad ? 4 : rk.scores_pair ? 2 : 1;
    pool.parallel_for((n + per - 1) / per, [&](int t, int thread) {
        const int r0 = t * per, rows = n - r0 < per ? n - r0 : per;
        float *sc = scratch + size_t(thread) * scratch_per_thread;  // [4][n] scores
        int32_t *keys = reinterpret_cast<int32_t *>(sc + 4 * size_t(n));
        for (int j = 0; j < n; ++j) keys[j] = j;
        for (int h = 0; h < n_heads; ++h) {
            const float *kh = qkv + d + size_t(h) * head_dim, *vh = kh + d;
            const float *q[4];
            float *o[4], *s[4];
            for (int i = 0; i < rows; ++i) {
                q[i] = qkv + size_t(r0 + i) * row + size_t(h) * head_dim;
                o[i] = out + size_t(r0 + i) * d + size_t(h) * head_dim;
                s[i] = sc + size_t(i) * n;
                std::fill(o[i], o[i] + head_dim, 0.0f);
            }
            for (int i = 0; i < rows;) {
                const int take = rows - i >= 4 && rk.scores_quad   ? 4
                                 : rows - i >= 2 && rk.scores_pair ? 2
                                                                   : 1;
                if (take == 4)
                    rk.scores_quad(s + i, q + i, kh, row, keys, n, head_dim, scale);
                else if (take == 2)
                    rk.scores_pair(s[i], s[i + 1], q[i], q[i + 1], kh, row, keys, n, head_dim,
                                   scale);
                else
                    rk.scores(s[i], q[i], kh, row, keys, n, head_dim, scale);
                for (int u = i; u < i + take; ++u) rk.softmax(s[u], n);
                if (take == 4)
                    rk.weighted_sum_quad(o + i, s + i, vh, row, keys, n, head_dim);
                else if (take == 2)
                    rk.weighted_sum_pair(o[i], o[i + 1], s[i], s[i + 1], vh, row, keys, n,
                                         head_dim);
                else
                    rk.weighted_sum(o[i], s[i], vh, row, keys, n, head_dim);
                i += take;
            }
        }
    });
}

}  // namespace bh07
