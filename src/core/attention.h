// Scaled dot-product attention kernels. head_dim = D, n_heads = Hq, n_kv_heads = Hkv (GQA: query
// head h reads kv head h / (Hq / Hkv)).
//
// masked_attention: queries q [n_q, Hq*D] at slots q_slots[n_q]; keys/values in a slot-indexed
//   cache k_cache, v_cache [Hkv, n_slots, D] (head-major); only the blocks the BlockMask stores are
//   visited, PARTIAL blocks check the rule and key_present[slot]. out [n_q, Hq*D].
// masked_attention_bf16: the same over a bf16 cache (keys [Hkv, n_slots, D], values in slot pairs
//   [Hkv, (n_slots + 1) / 2, D, 2]), through the lane kernels on bf16 operands (AVX-512 BF16).
// dense_attention: the ViT's full attention over a fused qkv [n, 3, Hq, D] (InternViT layout),
//   out [n, Hq*D]; a task is two query rows through the pair kernels where the path has them.
// scratch: per thread, `attention_scratch_floats(n_keys)` floats (dense) or
//   `masked_attention_scratch_floats(n_slots, Hq, Hkv, D)` (masked). With AVX-512 and D 16, 32,
//   64, 128 or 256, masked attention runs in lanes: a task is one kv head and the query heads of
//   up to 16 / (Hq / Hkv) rows (lane_chunks), 16 queries as a zmm's lanes, over blocks of 16 key
//   rows, then spans of value rows. Elsewhere a task is one kv head and up to 16 query rows; it
//   walks the slots in spans of 16 KiB of key rows, then of value rows, giving each of its queries
//   its keys in the span before the next, so a span is read from L2 once; the weighted sums add
//   span after span, which on every path gives one call's bits. Either way a row's outputs do not
//   depend on the rows beside it or on the threads.
// Heads of one kv head go in pairs where the path has pair kernels (AVX2, AVX-512, NEON): the same
// results.
// Softmax: max-subtracted; exp and the sum vectorised where the path has a kernel (AVX2, AVX-512,
// NEON:
// exp by range reduction and a degree-7 polynomial, within 2 ulp of std::exp; the sum in 8 or 16
// lanes, reduced in a fixed order), else std::exp summed in key order.
#pragma once

#include <cstddef>
#include <cstdint>
#include <type_traits>

namespace bh07 {

class ThreadPool;
class BlockMask;

// Per-thread scratch of dense_attention over n_keys keys, and of masked_attention.
size_t attention_scratch_floats(int n_keys);
size_t masked_attention_scratch_floats(int n_slots, int n_heads, int n_kv_heads, int head_dim);

// How masked_attention splits n_q query rows into chunks (a task is one kv head x one chunk): at
// most 16 rows each, fewer when threads would lack two tasks each, and spread evenly (every chunk
// has `per` rows but the last, which has the rest), so tasks cost about the same and the threads
// taking them as they come free finish together.
struct AttentionChunks {
    int chunks = 0, per = 0;
};
AttentionChunks attention_chunks(int n_q, int n_kv_heads, int threads);

void masked_attention(float *out, const float *q, int n_q, const int32_t *q_slots,
                      const float *k_cache, const float *v_cache, int n_heads, int n_kv_heads,
                      int head_dim, const BlockMask &mask, const uint8_t *key_present,
                      float *scratch, size_t scratch_per_thread, ThreadPool &pool);

// Whether masked attention runs in lanes for these sizes (every call of a session with this many
// slots), and whether it can do so on bf16 operands on this CPU.
bool lane_attention_fits(int n_heads, int n_kv_heads, int head_dim, int n_slots);
bool bf16_attention_available(int n_heads, int n_kv_heads, int head_dim, int n_slots);

// masked_attention on bf16 operands (only where bf16_attention_available): keys k_cache
// [Hkv, n_slots, D] bf16, values v_pairs [Hkv, (n_slots + 1) / 2, D, 2] bf16 (the value rows of
// slots 2i and 2i + 1 side by side, dim by dim). The queries and the probabilities are rounded to
// bf16 on the way in; every sum is f32. The same split into tasks as the lane path, so a row's
// outputs depend neither on the rows beside it nor on the threads.
void masked_attention_bf16(float *out, const float *q, int n_q, const int32_t *q_slots,
                           const uint16_t *k_cache, const uint16_t *v_pairs, int n_heads,
                           int n_kv_heads, int head_dim, const BlockMask &mask,
                           const uint8_t *key_present, float *scratch, size_t scratch_per_thread,
                           ThreadPool &pool);

void dense_attention(float *out, const float *qkv, int n, int n_heads, int head_dim, float *scratch,
                     size_t scratch_per_thread, ThreadPool &pool);

namespace attention_detail {
// The two inner loops of attention over rows keys[j] of stride ks / vs: scores[j] = scale *
// <q, k_j>, and out += sum_j p[j] v_j (every path: one chain per output dim, started from out and
// run over the keys in order, so summing a key list in consecutive pieces gives the bits of one
// call over all of it). The portable forms (any head_dim):
void scores_generic(float *scores, const float *q, const float *k, size_t ks, const int32_t *keys,
                    int n, int head_dim, float scale);
void weighted_sum_generic(float *out, const float *p, const float *v, size_t vs,
                          const int32_t *keys, int n, int head_dim);
// AVX2 forms of the two inner loops (head_dim a multiple of 8): scores[j] = scale * <q, k_j>, and
// out += sum_j p[j] v_j, over rows keys[j] of stride ks / vs.
void scores_avx2(float *scores, const float *q, const float *k, size_t ks, const int32_t *keys,
                 int n, int head_dim, float scale);
void weighted_sum_avx2(float *out, const float *p, const float *v, size_t vs, const int32_t *keys,
                       int n, int head_dim);
// scores[0 .. n) := softmax(scores) (max-subtracted): the portable form, and the vectorised ones
// (call only where the CPU has them). A NaN score makes the row NaN on every path.
void softmax_generic(float *scores, int n);
// The vector kernels' e^x: x = n ln2 + r (ln2 in two parts, so r is exact in float), e^r by its
// Taylor series to r^7, highest power first (Horner), times 2^n.
constexpr float kLog2e = 1.44269504088896341f, kLn2Hi = 0.693145751953125f,
                kLn2Lo = 1.428606765330187045e-06f;
constexpr float kExpTaylor[8] = {1.0f / 5040, 1.0f / 720, 1.0f / 120, 1.0f / 24,
                                 1.0f / 6,    0.5f,       1.0f,       1.0f};
void softmax_avx2(float *scores, int n);
void softmax_avx512(float *scores, int n);
// Their forms for a pair of queries over the same keys (GQA: two heads of one kv head), each result
// bit for bit the single-query kernel's, every K and V load used twice.
void scores_pair_avx2(float *s0, float *s1, const float *q0, const float *q1, const float *k,
                      size_t ks, const int32_t *keys, int n, int head_dim, float scale);
void weighted_sum_pair_avx2(float *out0, float *out1, const float *p0, const float *p1,
                            const float *v, size_t vs, const int32_t *keys, int n, int head_dim);
// The same four on AArch64 NEON (head_dim a multiple of 4; call only if cpu_has_neon()).
void scores_neon(float *scores, const float *q, const float *k, size_t ks, const int32_t *keys,
                 int n, int head_dim, float scale);
void weighted_sum_neon(float *out, const float *p, const float *v, size_t vs, const int32_t *keys,
                       int n, int head_dim);
void scores_pair_neon(float *s0, float *s1, const float *q0, const float *q1, const float *k,
                      size_t ks, const int32_t *keys, int n, int head_dim, float scale);
void weighted_sum_pair_neon(float *out0, float *out1, const float *p0, const float *p1,
                            const float *v, size_t vs, const int32_t *keys, int n, int head_dim);
void softmax_neon(float *scores, int n);
// The same with AVX-512 (head_dim a multiple of 16; call only if use_avx512()). Their scores do not
// depend on the key's place in the list or on the keys beside it (16 lanes summed in one fixed
// tree, for every key).
void scores_avx512(float *scores, const float *q, const float *k, size_t ks, const int32_t *keys,
                   int n, int head_dim, float scale);
void weighted_sum_avx512(float *out, const float *p, const float *v, size_t vs, const int32_t *keys,
                         int n, int head_dim);
// The two for a pair of queries over the same keys (GQA: two heads of one kv head), each result
// bit for bit the single-query kernel's, every K and V load used twice.
void scores_pair_avx512(float *s0, float *s1, const float *q0, const float *q1, const float *k,
                        size_t ks, const int32_t *keys, int n, int head_dim, float scale);
void weighted_sum_pair_avx512(float *out0, float *out1, const float *p0, const float *p1,
                              const float *v, size_t vs, const int32_t *keys, int n, int head_dim);
// And for four queries over the same keys (rows of the ViT, which all see every key): the single
// kernels' bits, every K and V load used four times. out, p, s and q: four pointers each.
void scores_quad_avx512(float *const *s, const float *const *q, const float *k, size_t ks,
                        const int32_t *keys, int n, int head_dim, float scale);
void weighted_sum_quad_avx512(float *const *out, const float *const *p, const float *v, size_t vs,
                              const int32_t *keys, int n, int head_dim);
// The lane kernels (AVX-512; call only if use_avx512()): up to 16 queries of one kv head as the
// lanes of a zmm, keys broadcast. qt [head_dim][16]: lane l's query dim d at qt[16 d + l]; rows
// of head_dim floats, consecutive. lane_scores: s[16 t + l] = scale * <q_l, row t of k> for the
// 16 rows from k. lane_softmax: over n slots of s [n][16], only lanes whose bit is set in
// lanes[j] (others become 0; a lane with no slot stays 0). lane_weighted_sum: out_t [head_dim][16]
// += sum over the n slots of p[j][l] * row j of v, slots with lanes[j] == 0 skipped. Each lane's
// result is one chain in dim order (scores) or slot order (sums): it depends on no other lane and
// on no slot outside its own set. Which head_dims have their own compiled loops:
bool lane_scores_compiled(int head_dim);
// Runs f(std::integral_constant<int, D>{}) for those head sizes (D 16, 32, 64, 128, 256: the key
// rows' stride a constant, one pointer for all 16 rows) and returns true; false for any other.
template <class F>
bool with_lane_dim(int head_dim, F &&f) {
    switch (head_dim) {
        case 16:
            return f(std::integral_constant<int, 16>{}), true;
        case 32:
            return f(std::integral_constant<int, 32>{}), true;
        case 64:
            return f(std::integral_constant<int, 64>{}), true;
        case 128:
            return f(std::integral_constant<int, 128>{}), true;
        case 256:
            return f(std::integral_constant<int, 256>{}), true;
        default:
            return false;
    }
}
void lane_scores_avx512(float *s, const float *qt, const float *k, int head_dim, float scale,
                        const float *ahead);
void lane_softmax_avx512(float *s, const uint16_t *lanes, int n);
// The lanes' queries in and outputs out (head_dim a multiple of 16): lane_gather: qt[16 d + l] =
// rows[l][d] for l < n, 0 for the other lanes; lane_scatter: rows[l][d] = out_t[16 d + l], l < n.
void lane_gather_avx512(float *qt, const float *const *rows, int n, int head_dim);
void lane_scatter_avx512(float *const *rows, int n, const float *out_t, int head_dim);
void lane_weighted_sum_avx512(float *out_t, const float *p, const float *v, const uint16_t *lanes,
                              int n, int head_dim, const float *ahead, int ahead_slots);
// The lane kernels on bf16 operands (attention_bf16.cpp: AVX-512 BF16; call only if
// use_avx512_bf16()), f32 sums. lane_queries_bf16: qt [head_dim][16] f32 -> qt2 [head_dim/2][16][2]
// bf16 (lane l's dims 2i, 2i + 1 at qt2[32 i + 2 l + 0 / 1]). lane_scores_bf16: lane_scores with k
// rows of bf16. lane_pairs_bf16: s [2 n_pairs][16] -> p2 [n_pairs][16][2] bf16, each slot's lanes
// outside lanes[j] zeroed (in place allowed: p2 == s). lane_weighted_sum_bf16: out_t += sum over
// the pairs of p2 times v2 [n_pairs][head_dim][2] (value rows of slots 2i, 2i + 1 side by side),
// pairs without lanes skipped and a slot without lanes adding nothing whatever its row holds.
void lane_queries_bf16(uint16_t *qt2, const float *qt, int head_dim);
void lane_scores_bf16(float *s, const uint16_t *qt2, const uint16_t *k, int head_dim, float scale,
                      const uint16_t *ahead);
void lane_pairs_bf16(uint16_t *p2, const float *s, const uint16_t *lanes, int n_pairs);
void lane_weighted_sum_bf16(float *out_t, const uint16_t *p2, const uint16_t *v2,
                            const uint16_t *lanes, int n_pairs, int head_dim, const uint16_t *ahead,
                            int ahead_pairs);
}  // namespace attention_detail

}  // namespace bh07
