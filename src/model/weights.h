// The model's tensors: where each lives (pointers into the mapped file or widened copies), and the
// one list of every tensor's official name and PyTorch shape (visit_tensors). The loader, the
// converter and the random-model generator all walk that list, so they cannot drift apart.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "core/gemm.h"
#include "model/hparams.h"

namespace bh07 {

// A Linear layer as stored by PyTorch: w [out, in] row-major (f32 or block-quantised),
// b [out] or nullptr.
struct Linear {
    WeightMatrix w;
    const float *b = nullptr;
};

struct VitLayer {
    Linear qkv, proj, fc1, fc2;
    const float *norm1_w = nullptr, *norm1_b = nullptr, *norm2_w = nullptr, *norm2_b = nullptr;
    const float *ls1 = nullptr, *ls2 = nullptr;  // layer scale (nullptr when the model has none)
};

// One expert's share of a MoT layer.
struct ExpertLayer {
    Linear q, k, v, o, gate, up, down;
    const float *q_norm = nullptr, *k_norm = nullptr;  // QK-norm weights [head_dim]
    const float *in_norm = nullptr, *post_norm = nullptr;
};

struct MotLayer {
    ExpertLayer und, act;
};

struct ModelWeights {
    // vision
    const float *cls = nullptr;  // [D]
    Linear patch;  // conv weight [D, 3, (tubelet,) p, p] seen as [D, patch_inputs] (always f32)
    const float *pos = nullptr;       // learned positions [n_tokens, D]
    const float *modality = nullptr;  // V-JEPA's modality embedding [D]
    std::vector<VitLayer> vit;
    const float *final_norm_w = nullptr, *final_norm_b = nullptr;  // LayerNorm after the blocks
    // connector: LayerNorm(4D) -> Linear -> GELU -> Linear
    const float *conn_ln_w = nullptr, *conn_ln_b = nullptr;
    Linear conn1, conn2;
    // transformer
    const float *embed = nullptr;    // [vocab, und_dim]
    const float *latents = nullptr;  // [K, und_dim]
    std::vector<MotLayer> layers;
    const float *norm_und = nullptr, *norm_act = nullptr;
    // heads
    Linear state1, state2;    // state encoder
    Linear act1, act2, act3;  // action encoder W1, W2, W3
    Linear dec1, dec2;        // action decoder
    // MPG (hp.mpg.present): action_to_vlm_proj, vlm_to_action_proj,
    // mpg.{obs,action,enhancement}_proj
    Linear act_to_und, und_to_act, mpg_obs, mpg_act, mpg_enh;
};

// How a random generator should initialise a tensor (the loader ignores it).
enum class InitKind : uint8_t { kWeight, kBias, kNorm, kLayerScale, kEmbedding };

struct TensorVisitor {
    virtual ~TensorVisitor() = default;
    // shape in PyTorch order. The loader fills exactly one of: *slot (a tensor read as f32) or
    // *matrix (a Linear weight, which may stay block-quantised); the other is nullptr.
    virtual void tensor(const std::string &name, const std::vector<uint64_t> &shape, InitKind kind,
                        const float **slot, WeightMatrix *matrix) = 0;
};

// Walks every tensor the runtime uses, in a fixed order, with its official checkpoint name.
void visit_tensors(const HParams &hp, ModelWeights *w, TensorVisitor &v);

// Official names the runtime knows but does not use (dropped by the converter): lm_head, the
// trainer's posterior branch (posterior.*) and V-JEPA's hierarchical norms_block.0-2.
bool is_unused_tensor(const std::string &name);

}  // namespace bh07
