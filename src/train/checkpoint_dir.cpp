#include "train/checkpoint_dir.h"

#include <sys/stat.h>

#include <cstdio>
#include <cstring>
#include <fstream>

#include "tools/checkpoint.h"

namespace bh07::train {

namespace {

std::string num(double v) {
    char b[40];
    std::snprintf(b, sizeof(b), "%.9g", v);  // a float survives the round trip
    return b;
}

// The official config.json keys for hp (what hparams_from_config reads back to the same hp).
std::string config_json(const HParams &hp, const StateInfo &s) {
    const VitParams &v = hp.vit;
    const LlmParams &l = hp.llm;
    std::string seq;
    for (Segment g : hp.sequence)
        seq += std::string(seq.empty() ? "\"" : ", \"") + segment_name(g) + "\"";
    auto arr = [](const std::vector<float> &a) {
        return "[" + num(a[0]) + ", " + num(a[1]) + ", " + num(a[2]) + "]";
    };
    // The layout's own keys: InternViT's config.json, or Meta's V-JEPA 2.1 constructor arguments.
    const std::string vit_keys =
        v.layout == VitLayout::kVjepa21
            ? std::string(", \"model_type\": \"vjepa2_1\", \"tubelet_size\": ") +
                  std::to_string(v.tubelet) + ", \"use_rope\": true, \"interpolate_rope\": " +
                  (v.rope_grid ? "true" : "false") +
                  ", \"modality_embedding\": " + (v.modality_embedding ? "true" : "false") +
                  ", \"use_silu\": false, \"qkv_bias\": true, \"n_registers\": 0"
                  ", \"has_cls_first\": false, \"is_causal\": false}"
            : std::string(", \"use_cls\": ") + (v.use_cls ? "true" : "false") +
                  ", \"layer_scale\": " + (v.layer_scale ? "true" : "false") +
                  ", \"qkv_bias\": true, \"qk_normalization\": false, \"norm_type\": "
                  "\"layer_norm\", \"hidden_act\": \"gelu\"}";
    return "{\n  \"model_type\": \"beingh\",\n  \"architectures\": [\"BeingH\"],\n"
           "  \"name_or_path\": \"" +
           hp.name +
           "\",\n"
           "  \"llm_config\": {\"hidden_size\": " +
           std::to_string(l.und_dim) + ", \"intermediate_size\": " + std::to_string(l.und_mlp) +
           ", \"num_hidden_layers\": " + std::to_string(l.n_layers) +
           ", \"num_attention_heads\": " + std::to_string(l.n_heads) +
           ", \"num_key_value_heads\": " + std::to_string(l.n_kv_heads) +
           ", \"head_dim\": " + std::to_string(l.head_dim) +
           ", \"rms_norm_eps\": " + num(l.rms_eps) + ", \"rope_theta\": " + num(l.rope_theta) +
           ", \"vocab_size\": " + std::to_string(l.vocab_size) +
           ", \"hidden_act\": \"silu\", \"attention_bias\": false, \"rope_scaling\": null"
           ", \"expert_config\": {\"hidden_size\": " +
           std::to_string(l.act_dim) + ", \"intermediate_size\": " + std::to_string(l.act_mlp) +
           "}},\n"
           "  \"vit_config\": {\"image_size\": " +
           std::to_string(v.image_size) + ", \"patch_size\": " + std::to_string(v.patch_size) +
           ", \"hidden_size\": " + std::to_string(v.dim) +
           ", \"num_hidden_layers\": " + std::to_string(v.n_layers) +
           ", \"num_attention_heads\": " + std::to_string(v.n_heads) +
           ", \"intermediate_size\": " + std::to_string(v.mlp_dim) +
           ", \"layer_norm_eps\": " + num(v.ln_eps) + vit_keys +
           ",\n  \"downsample_ratio\": " + num(1.0 / v.shuffle) +
           ",\n  \"force_image_size\": " + std::to_string(v.image_size) +
           ",\n  \"image_resize\": \"" + image_resize_name(v.resize) +
           "\",\n  \"image_mean\": " + arr(v.mean) + ",\n  \"image_std\": " + arr(v.std) +
           ",\n  \"action_chunk_length\": " + std::to_string(hp.chunk_len) +
           ",\n  \"num_inference_timesteps\": " + std::to_string(hp.default_steps) +
           ",\n  \"max_action_dim\": " + std::to_string(hp.action_dim) +
           ",\n  \"max_state_dim\": " + std::to_string(hp.state_dim) +
           ",\n  \"num_latent_queries\": " + std::to_string(hp.n_latents) +
           ",\n  \"num_views\": " + std::to_string(hp.n_views) +
           ",\n  \"num_frames\": " + std::to_string(hp.n_frames) +
           ",\n  \"max_text_tokens\": " + std::to_string(hp.max_text_tokens) +
           ",\n  \"sequence_template\": [" + seq + "]" +
           ",\n  \"action_bidirectional\": " + (hp.action_bidirectional ? "true" : "false") +
           (hp.rtc_max_delay ? ",\n  \"use_training_time_rtc\": true, \"simulated_delay\": " +
                                   std::to_string(hp.rtc_max_delay)
                             : std::string()) +
           ",\n  \"connector_layer_norm_eps\": " + num(l.connector_ln_eps) +
           ",\n  \"use_flow_matching\": true,\n  \"use_expert\": true, \"select_layer\": -1" +
           ",\n  \"posterior\": {\"resampler_blocks\": " + std::to_string(s.resampler_blocks) +
           ", \"resampler_heads\": " + std::to_string(s.resampler_heads) +
           ", \"resampler_mlp\": " + std::to_string(s.resampler_mlp) + "}\n}\n";
}

}  // namespace

Status write_checkpoint_dir(const std::string &dir, const HParams &hp, const StateInfo &sizes,
                            ParamStore &store) {
    if (hp.mpg.present || !hp.fixed.empty() || hp.obs_order != ObsOrder::kFrameMajor)
        return make_error(BH07_ERR_UNSUPPORTED,
                          "the checkpoint export writes the paper's layout only (no MPG, fixed "
                          "template runs or view-major frames)");
    const VitParams &v = hp.vit;
    if (v.layout == VitLayout::kVjepa21 && v.rope_grid &&
        v.rope_grid * v.patch_size != (v.patch_size == 16 ? 256u : 252u))
        return make_error(BH07_ERR_UNSUPPORTED,
                          "the checkpoint export: V-JEPA's config says interpolate_rope, which "
                          "means its own grid (256 px / 16 or 252 px / 14), not %u",
                          v.rope_grid);
    ::mkdir(dir.c_str(), 0755);
    {
        std::ofstream cfg(dir + "/config.json");
        cfg << config_json(hp, sizes);
        if (!cfg) return make_error(BH07_ERR_IO, "cannot write %s/config.json", dir.c_str());
    }
    // safetensors: u64 header length, the JSON header, then the f32 data in that order.
    std::string header = "{\"__metadata__\": {\"format\": \"pt\", \"writer\": \"bh07-train\"}";
    uint64_t at = 0;
    for (const Param &p : store.all()) {
        std::string shape;
        for (uint64_t d : p.shape) shape += (shape.empty() ? "" : ", ") + std::to_string(d);
        const uint64_t bytes = uint64_t(p.size()) * 4;
        header += ", \"" + p.name + "\": {\"dtype\": \"F32\", \"shape\": [" + shape +
                  "], \"data_offsets\": [" + std::to_string(at) + ", " +
                  std::to_string(at + bytes) + "]}";
        at += bytes;
    }
    header += "}";
    while (header.size() % 8) header += ' ';  // data 8-byte aligned, as the format advises
    std::ofstream out(dir + "/model.safetensors", std::ios::binary);
    const uint64_t n = header.size();
    out.write(reinterpret_cast<const char *>(&n), 8);
    out.write(header.data(), std::streamsize(n));
    for (const Param &p : store.all())
        out.write(reinterpret_cast<const char *>(p.value.data()), std::streamsize(p.size() * 4));
    if (!out) return make_error(BH07_ERR_IO, "cannot write %s/model.safetensors", dir.c_str());
    return Status::Ok();
}

Status read_checkpoint_dir(const std::string &dir, CheckpointDir *out) {
    Checkpoint ck;
    BH07_TRY(ck.open(dir));
    CheckpointDir r;
    r.hp = ck.hp();
    if (const json::Value *m = ck.config().get("image_resize");
        m && m->type == json::Value::kString)
        BH07_TRY(parse_image_resize(m->str, &r.hp.vit.resize));
    if (const json::Value *p = ck.config().get("posterior")) {
        for (auto kv : {std::make_pair("resampler_blocks", &r.sizes.resampler_blocks),
                        std::make_pair("resampler_heads", &r.sizes.resampler_heads),
                        std::make_pair("resampler_mlp", &r.sizes.resampler_mlp)}) {
            const json::Value *v = p->get(kv.first);
            if (v && v->is_number() && v->num >= 0 && v->num <= 1e6) *kv.second = uint32_t(v->num);
        }
    }
    for (const auto &kv : ck.tensors()) {
        std::vector<float> &dst = r.tensors[kv.first];
        uint64_t n = 1;
        for (uint64_t d : kv.second->shape) n *= d;
        dst.resize(size_t(n));
        safetensor_to_f32(*kv.second, dst.data());
    }
    *out = std::move(r);
    return Status::Ok();
}

}  // namespace bh07::train
