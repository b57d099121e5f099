// The official Being-H checkpoint layout: a directory with config.json and *.safetensors.
#pragma once

#include <map>
#include <memory>
#include <string>
#include <vector>

#include "model/hparams.h"
#include "tools/json.h"
#include "tools/safetensors.h"

namespace bh07 {

// config.json -> hyper-parameters. Keys read (defaults in brackets):
//   model_type "beingh"; llm_config.{hidden_size, intermediate_size, num_hidden_layers,
//   num_attention_heads, num_key_value_heads, head_dim [hidden/heads], rms_norm_eps [1e-6],
//   rope_theta [1e4, Qwen3Config's], vocab_size}; llm_config.expert_config.{hidden_size,
//   intermediate_size}; vit_config.{image_size, patch_size, hidden_size, num_hidden_layers,
//   num_attention_heads, intermediate_size, layer_norm_eps [1e-6], use_cls [true], layer_scale
//   [true]}; downsample_ratio [0.5]; action_chunk_length [16]; num_inference_timesteps [4];
//   max_action_dim [200]; max_state_dim [200]; num_latent_queries [0]; num_views [1];
//   num_frames [1]; sequence_template [text, obs, state, (latents,) actions];
//   action_bidirectional [false]; max_text_tokens [64]; connector_layer_norm_eps [1e-5];
//   use_mpg [false] with mpg_lambda [0], mpg_num_projections [32], mpg_refinement_iters [1],
//   mpg_gate_temperature [2] (model/mpg.h; mpg_use_stop_gradient is training-only);
//   use_training_time_rtc and use_inference_prefix_overwrite [false]
//   (both true: the prefix path's buckets in bf16, as the official policy computes them);
//   simulated_delay [none] (with use_training_time_rtc: the model's rtc_max_delay);
//   image_mean / image_std [ImageNet].
// vit_config.model_type "vjepa2_1" (absent: "intern_vit_6b") is the paper's V-JEPA 2.1 encoder
// (model/vision.h), its tensors under vit_model. in Meta's names; read: tubelet_size [2],
// interpolate_rope [false], modality_embedding [true] beside the sizes above (no CLS, no layer
// scale); refused unless as computed: use_rope (true; absent means false), use_silu (false),
// qkv_bias (true), n_registers (0), has_cls_first (false), is_causal (false).
// Not read: num_timestep_buckets (BeingHConfig overwrites it with 1000).
// Refused with UNSUPPORTED when present with another value than the one the runtime computes:
//   select_layer (-1), use_flow_matching (true; absent means false), use_expert (true),
//   attn_mode ("causal"), force_image_size (= vit_config.image_size), vit_config.{qkv_bias (true),
//   qk_normalization (false), norm_type ("layer_norm"), hidden_act ("gelu")},
//   llm_config.{hidden_act ("silu"), attention_bias (false), rope_scaling (null)},
//   expert_config.rms_norm_eps (= llm_config's).
// Absent, they mean the official classes' defaults: for vit_config.qkv_bias (false),
// qk_normalization (true) and norm_type ("rms_norm") that is not what the runtime computes, so a
// config must state them (InternViT-300M's own config.json does).
Status hparams_from_config(const json::Value &cfg, HParams *hp);

class Checkpoint {
  public:
    Status open(const std::string &dir);
    const HParams &hp() const { return hp_; }
    const json::Value &config() const { return config_; }
    // config.json gives no sequence_template: an official checkpoint, run with the official
    // prompt (tools/official_prompt.h). bh07's reference checkpoints state their template.
    bool official_prompt() const { return config_.get("sequence_template") == nullptr; }
    const std::map<std::string, const SafeTensor *> &tensors() const { return index_; }

  private:
    HParams hp_;
    json::Value config_;
    std::vector<std::unique_ptr<SafetensorsFile>> files_;
    std::map<std::string, const SafeTensor *> index_;
};

}  // namespace bh07
