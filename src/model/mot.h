// Mixture-of-Transformers stack: two experts (understanding, width Hu; action, width Ha) that
// each own their projections, norms and MLP, joined by ONE attention over the whole sequence.
//
// Shapes: q heads Hq, kv heads Hkv, head_dim Dh; qd = Hq*Dh, kvd = Hkv*Dh.
//   per expert e, rows x_e [n_e, H_e]:
//     h = RMSNorm(x_e); q = h Wq^T [n_e, qd]; k, v = h Wk^T, h Wv^T [n_e, kvd]
//     q, k: per-head RMSNorm (QK-norm), then rotate-half RoPE at each row's position id
//     k, v -> KV cache at each row's slot
//   joint block-sparse attention of every row over the cache (GQA)
//   per expert: x_e += o_proj(att); x_e += down(silu(gate(RMSNorm x_e)) * up(RMSNorm x_e))
//   after the last layer: x_e = final RMSNorm_e(x_e)
#pragma once

#include <cstdint>

#include "core/arena.h"
#include "model/model.h"

namespace bh07 {

class ThreadPool;
class BlockMask;

struct KvCache {
    // [n_layers, n_kv_heads, n_slots, head_dim]: one kv head's keys (and values) are contiguous,
    // so attention streams through them; slot-major rows (kvd floats apart) map every key of a
    // head to the same few cache sets, and a head's 640 KB on `wide` did not stay in L2.
    float *k = nullptr, *v = nullptr;
    // Or, where the session runs attention on bf16 operands (k and v then nullptr), the same keys
    // in bf16 and the values in slot pairs, [n_layers, n_kv_heads, pair_slots / 2, head_dim, 2]
    // (core/attention.h: masked_attention_bf16): half the bytes.
    uint16_t *k16 = nullptr, *v16 = nullptr;
    int n_slots = 0, pair_slots = 0;  // pair_slots: n_slots rounded up to even
    size_t kvd = 0;
    void plan(Arena &arena, const HParams &hp, int slots, bool bf16);
    bool bf16() const { return k16 != nullptr; }
    float *k_layer(int l) const { return k + size_t(l) * n_slots * kvd; }
    float *v_layer(int l) const { return v + size_t(l) * n_slots * kvd; }
    uint16_t *k16_layer(int l) const { return k16 + size_t(l) * n_slots * kvd; }
    uint16_t *v16_layer(int l) const { return v16 + size_t(l) * pair_slots * kvd; }
};

struct ExpertScratch {
    float *h = nullptr, *q = nullptr, *k = nullptr, *v = nullptr, *att = nullptr;
    float *gate = nullptr, *up = nullptr;
};

// The steps of one layer, in mot_forward's order (for the arena's lifetimes, core/arena.h): both
// experts project (norm, q/k/v, cache write), both attend, then each expert's output projection
// and MLP. No scratch value crosses a layer: the residual streams are the caller's.
enum MotStep : int {
    kMotProject = 0,
    kMotAttend = 1,
    kMotUndOut = 2,
    kMotUndMlp = 3,
    kMotActOut = 4,
    kMotActMlp = 5,
    kMotSteps = 6,
};

struct MotScratch {
    ExpertScratch und, act;
    float *attn_scratch = nullptr;
    size_t attn_scratch_per_thread = 0;
    // Scratch over steps first .. first + kMotSteps - 1 of the owner's timeline.
    void plan(Arena &arena, const HParams &hp, int max_und_rows, int max_act_rows, int n_slots,
              int n_threads, int first);
};

// Where the rows of one pass sit in the sequence.
struct MotContext {
    const BlockMask *mask = nullptr;
    const uint8_t *key_present = nullptr;                  // [n_slots]
    const int32_t *positions = nullptr;                    // [n_slots] position id of each slot
    const float *rope_cos = nullptr, *rope_sin = nullptr;  // [max_pos, Dh/2]
};

struct MotPass {
    int n_und = 0;
    const int32_t *und_slots = nullptr;
    float *x_und = nullptr;  // [n_und, Hu]: embeddings in, final-normed hidden states out
    int n_act = 0;
    const int32_t *act_slots = nullptr;
    float *x_act = nullptr;  // [n_act, Ha]
};

void mot_forward(const Model &m, MotScratch &s, KvCache &kv, const MotContext &ctx,
                 const MotPass &pass, Exec &ex);

}  // namespace bh07
