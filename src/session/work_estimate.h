// The arithmetic of one control step, from the hyper-parameters alone (bh07_session_plan).
//
// Counted: every matrix product (2 x rows x in x out: a multiply-add is two operations) and the
// attention products (scores and weighted sums: 2 x 2 x queries x keys x head_dim per head).
// Attention counts every planned key for every query (the causal mask halves the prefix's real
// work), so the figures are upper bounds. Norms, activations, RoPE and softmax are not counted:
// they are linear in the activations and small beside the products.
#pragma once

#include <cstdint>

#include "model/hparams.h"

namespace bh07 {

struct WorkEstimate {
    uint64_t flops_image = 0;     // one bh07_context_push_image (vision encoder + connector)
    uint64_t flops_forward = 0;   // one bh07_forward_latents with the instruction recomputed
    uint64_t flops_step = 0;      // one denoising step of bh07_sample_actions
    uint64_t flops_sample = 0;    // one bh07_sample_actions at the model's default_steps
    uint64_t flops_mpg_step = 0;  // MPG models: what refining one step of a refinement pass adds
};

// max_text_tokens: the session's instruction capacity (the forward counts all of it).
void estimate_work(const HParams &hp, uint32_t max_text_tokens, WorkEstimate *out);

}  // namespace bh07
