#include "tools/checkpoint.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <limits>
#include <sstream>

namespace bh07 {

namespace {

// A JSON number that fits a float (a cast of a larger double is undefined behaviour).
bool number_to_f32(const json::Value &v, float *out) {
    if (!v.is_number() || !(std::fabs(v.num) <= double(std::numeric_limits<float>::max())))
        return false;
    *out = float(v.num);
    return true;
}

struct Reader {
    const json::Value &root;
    Status st;
    const json::Value *at(const json::Value *obj, const char *key) {
        return obj ? obj->get(key) : nullptr;
    }
    uint32_t u32(const json::Value *obj, const char *key, const char *where, long dflt = -1) {
        const json::Value *v = at(obj, key);
        if (!v) {
            if (dflt < 0 && st.ok())
                st = make_error(BH07_ERR_FORMAT, "config.json: %s.%s is missing", where, key);
            return uint32_t(dflt < 0 ? 0 : dflt);
        }
        if (!v->is_number() || v->num < 0 || v->num > 4294967295.0 ||
            v->num != std::floor(v->num)) {
            if (st.ok())
                st = make_error(BH07_ERR_FORMAT, "config.json: %s.%s is not a count", where, key);
            return 0;
        }
        return uint32_t(v->num);
    }
    float f32(const json::Value *obj, const char *key, float dflt) {
        const json::Value *v = at(obj, key);
        if (!v) return dflt;
        float f = 0;
        if (!number_to_f32(*v, &f)) {
            if (st.ok())
                st = make_error(BH07_ERR_FORMAT, "config.json: %s is not a float number", key);
            return dflt;
        }
        return f;
    }
    bool boolean(const json::Value *obj, const char *key, bool dflt) {
        const json::Value *v = at(obj, key);
        if (!v) return dflt;
        if (v->type != json::Value::kBool) {
            if (st.ok()) st = make_error(BH07_ERR_FORMAT, "config.json: %s is not a bool", key);
            return dflt;
        }
        return v->b;
    }
};

}  // namespace

namespace {
// Keys of the official config whose values change the math in ways this runtime does not
// implement. An absent key means the official config class's default (BeingHConfig,
// InternVisionConfig, Qwen3Config), which for three ViT keys is the 6B model's and not what the
// runtime computes: such a config is refused too, naming the key and the default.
struct Refusal {
    const char *layout;   // the vision layout it applies to (vit_config.model_type); "" any
    const char *section;  // "" top level, else vit_config / llm_config
    const char *key;
    json::Value::Type type;
    const char *supported;         // the one value the runtime runs, as text
    const char *official_default;  // what an absent key means
};
const Refusal kRefusals[] = {
    {"", "", "select_layer", json::Value::kNumber, "-1", "-1"},
    {"", "", "use_flow_matching", json::Value::kBool, "true", "false"},
    {"", "", "use_expert", json::Value::kBool, "true", "true"},
    {"", "", "attn_mode", json::Value::kString, "causal", "causal"},
    {"internvit", "vit_config", "qkv_bias", json::Value::kBool, "true", "false"},
    {"internvit", "vit_config", "qk_normalization", json::Value::kBool, "false", "true"},
    {"internvit", "vit_config", "norm_type", json::Value::kString, "layer_norm", "rms_norm"},
    {"internvit", "vit_config", "hidden_act", json::Value::kString, "gelu", "gelu"},
    // Meta's VisionTransformer arguments (app/vjepa_2_1), defaults as its constructor has them.
    {"vjepa2_1", "vit_config", "use_rope", json::Value::kBool, "true", "false"},
    {"vjepa2_1", "vit_config", "use_silu", json::Value::kBool, "false", "false"},
    {"vjepa2_1", "vit_config", "qkv_bias", json::Value::kBool, "true", "true"},
    {"vjepa2_1", "vit_config", "n_registers", json::Value::kNumber, "0", "0"},
    {"vjepa2_1", "vit_config", "has_cls_first", json::Value::kBool, "false", "false"},
    {"vjepa2_1", "vit_config", "is_causal", json::Value::kBool, "false", "false"},
    {"", "llm_config", "hidden_act", json::Value::kString, "silu", "silu"},
    {"", "llm_config", "attention_bias", json::Value::kBool, "false", "false"},
    {"", "llm_config", "rope_scaling", json::Value::kNull, "null", "null"},
};

std::string as_text(const json::Value &v) {
    switch (v.type) {
        case json::Value::kNull:
            return "null";
        case json::Value::kBool:
            return v.b ? "true" : "false";
        case json::Value::kNumber: {
            char buf[32];
            std::snprintf(buf, sizeof(buf), "%g", v.num);
            return buf;
        }
        case json::Value::kString:
            return v.str;
        default:
            return v.type == json::Value::kArray ? "[...]" : "{...}";
    }
}

Status check_supported(const json::Value &cfg, const char *layout) {
    for (const Refusal &r : kRefusals) {
        if (*r.layout && std::string(r.layout) != layout) continue;
        const json::Value *sec = *r.section ? cfg.get(r.section) : &cfg;
        const json::Value *v = sec ? sec->get(r.key) : nullptr;
        if (!v) {
            if (std::string(r.official_default) != r.supported)
                return make_error(BH07_ERR_UNSUPPORTED,
                                  "config.json: %s.%s is absent, which officially means %s; this "
                                  "runtime computes only %s (state it if the model has it)",
                                  r.section, r.key, r.official_default, r.supported);
            continue;
        }
        const std::string got = as_text(*v);
        if (v->type != r.type || got != r.supported)
            return make_error(BH07_ERR_UNSUPPORTED,
                              "config.json: %s%s%s = %s is not supported by this runtime (only %s)",
                              r.section, *r.section ? "." : "", r.key, got.c_str(), r.supported);
    }
    return Status::Ok();
}
}  // namespace

Status hparams_from_config(const json::Value &cfg, HParams *out) {
    Reader r{cfg, Status::Ok()};
    HParams hp;
    const json::Value *mt = cfg.get("model_type");
    if (!mt || mt->type != json::Value::kString || mt->str != "beingh")
        return make_error(BH07_ERR_FORMAT, "config.json: model_type is not \"beingh\"");
    const json::Value *llm = cfg.get("llm_config"), *vit = cfg.get("vit_config");
    if (!llm || !vit)
        return make_error(BH07_ERR_FORMAT, "config.json: llm_config/vit_config missing");
    const json::Value *ex = llm->get("expert_config");
    if (!ex) return make_error(BH07_ERR_FORMAT, "config.json: llm_config.expert_config missing");
    // The vision encoder's family: InternViT's config says intern_vit_6b (or nothing, as bh07's
    // older reference checkpoints), V-JEPA 2.1's vjepa2_1.
    const json::Value *vt = vit->get("model_type");
    if (vt && vt->type != json::Value::kString)
        return make_error(BH07_ERR_FORMAT, "config.json: vit_config.model_type is not a string");
    const std::string vit_type = vt ? vt->str : "intern_vit_6b";
    if (vit_type != "intern_vit_6b" && vit_type != "vjepa2_1")
        return make_error(BH07_ERR_UNSUPPORTED,
                          "config.json: vit_config.model_type '%.40s' (this build: intern_vit_6b, "
                          "vjepa2_1)",
                          vit_type.c_str());
    const bool vjepa = vit_type == "vjepa2_1";
    BH07_TRY(check_supported(cfg, vjepa ? "vjepa2_1" : "internvit"));
    LlmParams &l = hp.llm;
    l.und_dim = r.u32(llm, "hidden_size", "llm_config");
    l.und_mlp = r.u32(llm, "intermediate_size", "llm_config");
    l.n_layers = r.u32(llm, "num_hidden_layers", "llm_config");
    l.n_heads = r.u32(llm, "num_attention_heads", "llm_config");
    l.n_kv_heads = r.u32(llm, "num_key_value_heads", "llm_config", l.n_heads);
    l.head_dim = r.u32(llm, "head_dim", "llm_config", l.n_heads ? l.und_dim / l.n_heads : 0);
    l.vocab_size = r.u32(llm, "vocab_size", "llm_config");
    l.rms_eps = r.f32(llm, "rms_norm_eps", 1e-6f);
    l.rope_theta = r.f32(llm, "rope_theta", 1e4f);  // Qwen3Config's default
    // One RMSNorm epsilon serves both experts: an expert_config with its own is refused.
    if (const json::Value *e = ex->get("rms_norm_eps")) {
        float eps = 0;
        if (!number_to_f32(*e, &eps) || eps != l.rms_eps)
            return make_error(BH07_ERR_UNSUPPORTED,
                              "config.json: expert_config.rms_norm_eps = %s differs from "
                              "llm_config.rms_norm_eps = %g: one epsilon for both experts only",
                              as_text(*e).c_str(), double(l.rms_eps));
    }
    l.act_dim = r.u32(ex, "hidden_size", "expert_config");
    l.act_mlp = r.u32(ex, "intermediate_size", "expert_config");
    l.connector_ln_eps = r.f32(&cfg, "connector_layer_norm_eps", 1e-5f);
    VitParams &v = hp.vit;
    v.image_size = r.u32(vit, "image_size", "vit_config");
    // The policy sizes its image transform by force_image_size: another size than the ViT's
    // would need its position embeddings resampled, which this runtime does not do.
    if (const json::Value *f = cfg.get("force_image_size"); f && f->type != json::Value::kNull) {
        if (!f->is_number() || f->num != double(v.image_size))
            return make_error(BH07_ERR_UNSUPPORTED,
                              "config.json: force_image_size %s differs from vit_config.image_size "
                              "%u (resampled position embeddings are not in this build)",
                              as_text(*f).c_str(), v.image_size);
    }
    v.patch_size = r.u32(vit, "patch_size", "vit_config");
    v.dim = r.u32(vit, "hidden_size", "vit_config");
    v.n_layers = r.u32(vit, "num_hidden_layers", "vit_config");
    v.n_heads = r.u32(vit, "num_attention_heads", "vit_config");
    v.mlp_dim = r.u32(vit, "intermediate_size", "vit_config");
    v.ln_eps = r.f32(vit, "layer_norm_eps", 1e-6f);
    v.use_cls = r.boolean(vit, "use_cls", !vjepa);
    v.layer_scale = r.boolean(vit, "layer_scale", !vjepa);
    if (vjepa) {
        v.layout = VitLayout::kVjepa21;
        v.position_embedding = "rope3d";
        v.tubelet = r.u32(vit, "tubelet_size", "vit_config", 2);
        v.modality_embedding = r.boolean(vit, "modality_embedding", true);
        v.final_norm = true;
        // interpolate_rope scales positions to the grid V-JEPA was pretrained at: 256 px for
        // patch 16, 252 px for patch 14 (the only two its code knows).
        if (r.boolean(vit, "interpolate_rope", false)) {
            if (v.patch_size != 14 && v.patch_size != 16)
                return make_error(BH07_ERR_UNSUPPORTED,
                                  "config.json: vit_config.interpolate_rope with patch size %u "
                                  "(V-JEPA defines its grid for 14 and 16 only)",
                                  v.patch_size);
            v.rope_grid = (v.patch_size == 16 ? 256 : 252) / v.patch_size;
        }
    }
    float ratio = r.f32(&cfg, "downsample_ratio", 0.5f);
    if (!(ratio > 0.0f) || ratio > 1.0f ||
        std::fabs(1.0f / ratio - std::round(1.0f / ratio)) > 1e-4f)
        return make_error(BH07_ERR_FORMAT, "config.json: downsample_ratio %g is not 1/n", ratio);
    v.shuffle = uint32_t(std::lround(1.0f / ratio));
    for (const char *key : {"image_mean", "image_std"}) {
        const json::Value *a = cfg.get(key);
        if (!a) continue;
        if (a->type != json::Value::kArray || a->arr.size() != 3)
            return make_error(BH07_ERR_FORMAT, "config.json: %s needs 3 numbers", key);
        std::vector<float> &dst = std::string(key) == "image_mean" ? v.mean : v.std;
        for (size_t i = 0; i < 3; ++i)
            if (!number_to_f32(a->arr[i], &dst[i]))
                return make_error(BH07_ERR_FORMAT, "config.json: %s needs 3 numbers", key);
    }
    hp.chunk_len = r.u32(&cfg, "action_chunk_length", "config", 16);  // BeingHConfig's default
    hp.default_steps = r.u32(&cfg, "num_inference_timesteps", "config", 4);
    hp.action_dim = r.u32(&cfg, "max_action_dim", "config", 200);
    hp.state_dim = r.u32(&cfg, "max_state_dim", "config", 200);
    hp.n_latents = r.u32(&cfg, "num_latent_queries", "config", 0);
    hp.n_views = r.u32(&cfg, "num_views", "config", 1);
    hp.n_frames = r.u32(&cfg, "num_frames", "config", 1);
    hp.max_text_tokens = r.u32(&cfg, "max_text_tokens", "config", 64);
    hp.action_bidirectional = r.boolean(&cfg, "action_bidirectional", false);
    // Timestep buckets: BeingHConfig sets num_timestep_buckets = 1000 after reading the file, so
    // a value in config.json never reaches the official model; 1000 it is. A checkpoint trained
    // with training-time RTC (and prefix overwrite at inference) is run by the official policy in
    // bf16 on its prefix path: its buckets there are bf16 arithmetic (HParams::time_bucket).
    hp.time_buckets = 1000;
    const bool rtc = r.boolean(&cfg, "use_training_time_rtc", false);
    if (rtc && r.boolean(&cfg, "use_inference_prefix_overwrite", false))
        hp.prefix_bucket = PrefixBucket::kBf16;
    // The official model trains with RTC only when simulated_delay is set too.
    const json::Value *delay = cfg.get("simulated_delay");
    hp.rtc_max_delay =
        rtc && delay && delay->is_number() ? r.u32(&cfg, "simulated_delay", "config", 0) : 0;
    // MPG (BeingHConfig's defaults): its tensors are then required; it runs when lambda > 0.
    hp.mpg.present = r.boolean(&cfg, "use_mpg", false);
    hp.mpg.lambda = r.f32(&cfg, "mpg_lambda", 0.0f);
    hp.mpg.projections = r.u32(&cfg, "mpg_num_projections", "config", 32);
    hp.mpg.refinement_iters = r.u32(&cfg, "mpg_refinement_iters", "config", 1);
    hp.mpg.temperature = r.f32(&cfg, "mpg_gate_temperature", 2.0f);
    BH07_TRY(r.st);
    std::vector<std::string> seq;
    if (const json::Value *t = cfg.get("sequence_template")) {
        if (t->type != json::Value::kArray)
            return make_error(BH07_ERR_FORMAT, "config.json: sequence_template is not an array");
        for (const auto &e : t->arr) seq.push_back(e.str);
    } else {
        seq = {"text", "obs", "state"};
        if (hp.n_latents) seq.push_back("latents");
        seq.push_back("actions");
    }
    BH07_TRY(parse_sequence_template(seq, &hp.sequence));
    if (const json::Value *n = cfg.get("name_or_path"); n && n->type == json::Value::kString)
        hp.name = n->str;
    BH07_TRY(with_context(hp.validate(), "config.json"));
    *out = hp;
    return Status::Ok();
}

Status Checkpoint::open(const std::string &dir) {
    std::string text;
    BH07_TRY(json::read_file(dir + "/config.json", size_t(16) << 20, &text));
    BH07_TRY(with_context(json::parse(text.data(), text.size(), &config_), "config.json"));
    BH07_TRY(hparams_from_config(config_, &hp_));
    if (hp_.name.empty()) hp_.name = dir.substr(dir.find_last_of('/') + 1);
    return open_safetensors_dir(dir, &files_, &index_);
}

}  // namespace bh07
