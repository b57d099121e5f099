// bh07-convert assemble: a model of the paper's H0.7 architecture from public pretrained parts,
// ready for bh07-train.
//
//   vision       Meta's V-JEPA 2.1 encoder as Meta publishes it (torch.save .pt; the state dict
//                under ema_encoder / target_encoder / encoder, names with or without module. and
//                backbone.), as the context encoder (and, in bh07-train, the frozen future one).
//                Its width gives the heads (Meta's vit_base 12, vit_large 16, vit_huge 16,
//                vit_giant 22, vit_gigantic 26) unless --vision-heads says; tubelet 2 takes its
//                video tokenizer (patch_embed, video_mod_embed), 1 its image one. Read as Meta's
//                hub builder runs it: 3-D RoPE interpolated from the 256 px grid, final
//                norms_block[-1]. Tensors of features bh07 does not run (a position table, CLS or
//                register tokens, a SwiGLU MLP, ...) are refused by name.
//   und          a Qwen3 causal LM (Hugging Face layout: config.json, *.safetensors, and
//                tokenizer.json if there) as the understanding expert: embeddings, every layer,
//                the final norm; lm_head is dropped.
//   act          optional, a Qwen3 causal LM (e.g. Qwen3-0.6B) as the action expert: its layers
//                and final norm (its embeddings are not used); it must share the understanding
//                expert's layers, heads, kv heads, head size, RMSNorm epsilon and RoPE theta (one
//                joint attention). Without it the action expert starts random at Qwen3-0.6B's
//                widths (1024, MLP 3072).
// Everything else starts random (seeded: init_tensor's kTraining, tools/presets.h): the connector,
// latent queries, state encoder, action encoder and decoder (and the action expert without --act).
#pragma once

#include <map>
#include <memory>
#include <string>
#include <vector>

#include "model/hparams.h"
#include "model/weights.h"
#include "tools/safetensors.h"
#include "tools/tokenizer_json.h"
#include "tools/torch_checkpoint.h"

namespace bh07 {

struct AssembleOptions {
    std::string vision, vision_key;  // key "": ema_encoder, target_encoder, encoder, ""
    uint32_t vision_heads = 0;       // 0: from the width
    uint32_t tubelet = 2;
    std::string und, act;  // Qwen3 directories (act "": random)
    uint32_t image_size = 224, views = 1, frames = 4, chunk = 20, latents = 16;
    uint32_t max_text_tokens = 128;
};

struct Assembled {
    HParams hp;
    std::map<std::string, const SafeTensor *> tensors;  // by the model's official names
    std::vector<std::string> notes;                     // what was dropped, and why
    TokenizerData tokenizer;                            // the understanding expert's, if given
    bool has_tokenizer = false;
    // The files the tensors point into.
    std::unique_ptr<TorchCheckpoint> vision;
    std::vector<std::unique_ptr<SafetensorsFile>> shards;
};

Status assemble(const AssembleOptions &opt, Assembled *out);

}  // namespace bh07
