#include "model/tensor_names.h"

#include <cctype>

namespace bh07 {

namespace {

// Official name (suffix .weight/.bias removed, layer index as '#') -> GGUF name.
struct NameMap {
    const char *official, *gguf;
};
const NameMap kNames[] = {
    {"vit_model.embeddings.class_embedding", "v.cls_embd"},
    {"vit_model.embeddings.patch_embedding", "v.patch_embd"},
    {"vit_model.embeddings.position_embedding", "v.position_embd"},
    {"vit_model.encoder.layers.#.attn.qkv", "v.blk.#.attn_qkv"},
    {"vit_model.encoder.layers.#.attn.proj", "v.blk.#.attn_out"},
    {"vit_model.encoder.layers.#.mlp.fc1", "v.blk.#.ffn_up"},
    {"vit_model.encoder.layers.#.mlp.fc2", "v.blk.#.ffn_down"},
    {"vit_model.encoder.layers.#.norm1", "v.blk.#.ln1"},
    {"vit_model.encoder.layers.#.norm2", "v.blk.#.ln2"},
    {"vit_model.encoder.layers.#.ls1", "v.blk.#.ls1"},
    {"vit_model.encoder.layers.#.ls2", "v.blk.#.ls2"},
    {"vit_model.patch_embed.proj", "v.patch_embd"},
    {"vit_model.patch_embed_img.proj", "v.patch_embd"},
    {"vit_model.video_mod_embed", "v.modality_embd"},
    {"vit_model.img_mod_embed", "v.modality_embd"},
    {"vit_model.blocks.#.attn.qkv", "v.blk.#.attn_qkv"},
    {"vit_model.blocks.#.attn.proj", "v.blk.#.attn_out"},
    {"vit_model.blocks.#.mlp.fc1", "v.blk.#.ffn_up"},
    {"vit_model.blocks.#.mlp.fc2", "v.blk.#.ffn_down"},
    {"vit_model.blocks.#.norm1", "v.blk.#.ln1"},
    {"vit_model.blocks.#.norm2", "v.blk.#.ln2"},
    {"vit_model.norms_block.3", "v.post_ln"},
    {"connector.mlp1.0", "mm.ln"},
    {"connector.mlp1.1", "mm.fc1"},
    {"connector.mlp1.3", "mm.fc2"},
    {"language_model.model.embed_tokens", "token_embd"},
    {"latent_queries", "latent_queries"},
    {"language_model.model.layers.#.self_attn.q_proj", "blk.#.attn_q"},
    {"language_model.model.layers.#.self_attn.k_proj", "blk.#.attn_k"},
    {"language_model.model.layers.#.self_attn.v_proj", "blk.#.attn_v"},
    {"language_model.model.layers.#.self_attn.o_proj", "blk.#.attn_output"},
    {"language_model.model.layers.#.self_attn.q_norm", "blk.#.attn_q_norm"},
    {"language_model.model.layers.#.self_attn.k_norm", "blk.#.attn_k_norm"},
    {"language_model.model.layers.#.mlp.gate_proj", "blk.#.ffn_gate"},
    {"language_model.model.layers.#.mlp.up_proj", "blk.#.ffn_up"},
    {"language_model.model.layers.#.mlp.down_proj", "blk.#.ffn_down"},
    {"language_model.model.layers.#.input_layernorm", "blk.#.attn_norm"},
    {"language_model.model.layers.#.post_attention_layernorm", "blk.#.ffn_norm"},
    {"language_model.model.layers.#.self_attn.q_proj_mot_gen", "blk.#.act.attn_q"},
    {"language_model.model.layers.#.self_attn.k_proj_mot_gen", "blk.#.act.attn_k"},
    {"language_model.model.layers.#.self_attn.v_proj_mot_gen", "blk.#.act.attn_v"},
    {"language_model.model.layers.#.self_attn.o_proj_mot_gen", "blk.#.act.attn_output"},
    {"language_model.model.layers.#.self_attn.q_norm_mot_gen", "blk.#.act.attn_q_norm"},
    {"language_model.model.layers.#.self_attn.k_norm_mot_gen", "blk.#.act.attn_k_norm"},
    {"language_model.model.layers.#.mlp_mot_gen.gate_proj", "blk.#.act.ffn_gate"},
    {"language_model.model.layers.#.mlp_mot_gen.up_proj", "blk.#.act.ffn_up"},
    {"language_model.model.layers.#.mlp_mot_gen.down_proj", "blk.#.act.ffn_down"},
    {"language_model.model.layers.#.input_layernorm_mot_gen", "blk.#.act.attn_norm"},
    {"language_model.model.layers.#.post_attention_layernorm_mot_gen", "blk.#.act.ffn_norm"},
    {"language_model.model.norm", "output_norm"},
    {"language_model.model.norm_mot_gen", "act.output_norm"},
    {"proprio_encoder_robot.layer1", "state_enc.fc1"},
    {"proprio_encoder_robot.layer2", "state_enc.fc2"},
    {"action_encoder.W1", "act_enc.w1"},
    {"action_encoder.W2", "act_enc.w2"},
    {"action_encoder.W3", "act_enc.w3"},
    {"action_decoder.layer1", "act_dec.fc1"},
    {"action_decoder.layer2", "act_dec.fc2"},
    {"action_to_vlm_proj", "mpg.act_to_und"},
    {"vlm_to_action_proj", "mpg.und_to_act"},
    {"mpg.obs_proj", "mpg.obs_proj"},
    {"mpg.action_proj", "mpg.act_proj"},
    {"mpg.enhancement_proj", "mpg.enh_proj"},
};

bool ends_with(const std::string &s, const char *tail) {
    const std::string t(tail);
    return s.size() >= t.size() && s.compare(s.size() - t.size(), t.size(), t) == 0;
}

}  // namespace

std::string gguf_tensor_name(const std::string &official) {
    std::string base = official, suffix;
    for (const char *tail : {".weight", ".bias"})
        if (ends_with(base, tail)) {
            suffix = tail;
            base.resize(base.size() - suffix.size());
            break;
        }
    std::string layer;  // the first "layers.N" (V-JEPA: "blocks.N") becomes "layers.#"
    size_t at = base.find("layers."), skip = 7;
    if (at == std::string::npos) at = base.find("blocks."), skip = 7;
    if (at != std::string::npos) {
        size_t b = at + skip, e = b;
        while (e < base.size() && std::isdigit(static_cast<unsigned char>(base[e]))) ++e;
        if (e == b) return "";
        layer = base.substr(b, e - b);
        base.replace(b, e - b, "#");
    }
    for (const NameMap &n : kNames) {
        if (base != n.official) continue;
        std::string out = n.gguf;
        const size_t hash = out.find('#');
        if (hash != std::string::npos) out.replace(hash, 1, layer);
        return out + suffix;
    }
    return "";
}

std::vector<uint64_t> gguf_tensor_shape(const std::vector<uint64_t> &shape) {
    if (shape.size() <= 4) return shape;
    std::vector<uint64_t> out = {shape[0], 1, shape[shape.size() - 2], shape.back()};
    for (size_t d = 1; d + 2 < shape.size(); ++d) out[1] *= shape[d];
    return out;
}

}  // namespace bh07
