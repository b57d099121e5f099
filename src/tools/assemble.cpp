#include "tools/assemble.h"

#include <cmath>
#include <cstdio>
#include <set>

#include "tools/json.h"

namespace bh07 {

namespace {

Status refuse(const std::string &file, const char *fmt, const std::string &a,
              const std::string &b = "") {
    char msg[512];
    std::snprintf(msg, sizeof(msg), fmt, a.c_str(), b.c_str());
    return make_error(BH07_ERR_UNSUPPORTED, "%s: %s", file.c_str(), msg);
}

bool starts(const std::string &s, const char *prefix) {
    return s.rfind(prefix, 0) == 0;
}

// Meta's ViT widths and their heads (app/vjepa_2_1/models/vision_transformer.py).
uint32_t vjepa_heads(uint32_t width) {
    switch (width) {
        case 768:
            return 12;  // vit_base
        case 1024:
            return 16;  // vit_large
        case 1280:
            return 16;  // vit_huge
        case 1408:
            return 22;  // vit_giant
        case 1664:
            return 26;  // vit_gigantic
        default:
            return 0;
    }
}

// ------------------------------------------------------------------------- V-JEPA 2.1 encoder

Status add_vision(const AssembleOptions &opt, Assembled *as) {
    BH07_TRY(TorchCheckpoint::open(opt.vision, &as->vision));
    const auto &dicts = as->vision->state_dicts();
    const std::map<std::string, SafeTensor> *sd = nullptr;
    std::string key = opt.vision_key;
    if (key.empty()) {
        for (const char *k : {"ema_encoder", "target_encoder", "encoder", ""})
            if (dicts.count(k)) {
                key = k;
                break;
            }
    }
    auto it = dicts.find(key);
    if (it == dicts.end()) {
        std::string have;
        for (const auto &kv : dicts) have += (have.empty() ? "" : ", ") + kv.first;
        return make_error(BH07_ERR_NOT_FOUND, "%s: no state dict '%s' (it has: %s)",
                          opt.vision.c_str(), key.c_str(), have.c_str());
    }
    sd = &it->second;
    const std::string v_tok = opt.tubelet > 1 ? "patch_embed." : "patch_embed_img.";
    const std::string v_mod = opt.tubelet > 1 ? "video_mod_embed" : "img_mod_embed";
    const std::string other_tok = opt.tubelet > 1 ? "patch_embed_img." : "patch_embed.";
    const std::string other_mod = opt.tubelet > 1 ? "img_mod_embed" : "video_mod_embed";
    VitParams &v = as->hp.vit;
    uint32_t depth = 0;
    bool modality = false;
    for (const auto &kv : *sd) {
        std::string n = kv.first;  // DDP's module. and the app's backbone. are not names
        for (const char *strip : {"module.", "backbone."})
            if (starts(n, strip)) n = n.substr(std::string(strip).size());
        const std::string &src = key.empty() ? kv.first : key + "/" + kv.first;
        if (starts(n, other_tok.c_str()) || n == other_mod || starts(n, "norms_block.0.") ||
            starts(n, "norms_block.1.") || starts(n, "norms_block.2.")) {
            as->notes.push_back("dropping " + src + " (not what this tubelet and output use)");
            continue;
        }
        bool known = starts(n, v_tok.c_str()) || n == v_mod || starts(n, "norms_block.3.");
        if (starts(n, "blocks.")) {
            const size_t dot = n.find('.', 7);
            const std::string rest = dot == std::string::npos ? "" : n.substr(dot + 1);
            static const std::set<std::string> kBlock = {
                "norm1.weight",     "norm1.bias",     "attn.qkv.weight", "attn.qkv.bias",
                "attn.proj.weight", "attn.proj.bias", "norm2.weight",    "norm2.bias",
                "mlp.fc1.weight",   "mlp.fc1.bias",   "mlp.fc2.weight",  "mlp.fc2.bias"};
            known = kBlock.count(rest) > 0;
            if (rest == "mlp.fc3.weight")
                return refuse(opt.vision, "%s: a SwiGLU MLP (use_silu), which bh07 does not run",
                              src);
            if (rest == "norm1.weight") ++depth;
        }
        if (!known)
            return refuse(opt.vision,
                          "%s: a feature of the V-JEPA encoder bh07 does not run (it takes the "
                          "RoPE encoder with %s tokenizer, blocks, norms_block.3)",
                          src, v_tok);
        modality |= n == v_mod;
        as->tensors["vit_model." + n] = &kv.second;
    }
    const SafeTensor *patch = as->tensors.count("vit_model." + v_tok + "proj.weight")
                                  ? as->tensors["vit_model." + v_tok + "proj.weight"]
                                  : nullptr;
    if (!patch || patch->shape.size() != 5 || patch->shape[1] != 3 ||
        patch->shape[2] != opt.tubelet || patch->shape[3] != patch->shape[4] ||
        as->tensors.count("vit_model.blocks.0.mlp.fc1.weight") == 0)
        return make_error(BH07_ERR_FORMAT,
                          "%s: no %sproj.weight of [D, 3, %u, p, p] (tubelet %u), or no blocks",
                          opt.vision.c_str(), v_tok.c_str(), opt.tubelet, opt.tubelet);
    v.layout = VitLayout::kVjepa21;
    v.dim = uint32_t(patch->shape[0]);
    v.patch_size = uint32_t(patch->shape[3]);
    v.tubelet = opt.tubelet;
    v.n_layers = depth;
    v.mlp_dim = uint32_t(as->tensors["vit_model.blocks.0.mlp.fc1.weight"]->shape[0]);
    v.n_heads = opt.vision_heads ? opt.vision_heads : vjepa_heads(v.dim);
    if (v.n_heads == 0)
        return make_error(BH07_ERR_INVALID_ARGUMENT,
                          "%s: a width of %u is none of Meta's ViTs: give --vision-heads",
                          opt.vision.c_str(), v.dim);
    v.image_size = opt.image_size;
    v.use_cls = v.layer_scale = false;
    v.position_embedding = "rope3d";
    v.modality_embedding = modality;
    v.final_norm = true;
    // Meta's hub builds the 2.1 encoders with interpolate_rope: its grid is 256 px / 16 (252 / 14).
    v.rope_grid = v.patch_size == 14 ? 18 : 256 / v.patch_size;
    v.resize = ImageResize::kShorterBicubicCrop;
    return Status::Ok();
}

// ------------------------------------------------------------------------- Qwen3 experts

struct Qwen3 {
    LlmParams p;  // und_dim / und_mlp hold its width and MLP
    std::map<std::string, const SafeTensor *> tensors;
};

Status read_qwen3(const std::string &dir, Assembled *as, Qwen3 *q) {
    std::string text;
    json::Value cfg;
    BH07_TRY(json::read_file(dir + "/config.json", size_t(16) << 20, &text));
    BH07_TRY(
        with_context(json::parse(text.data(), text.size(), &cfg), (dir + "/config.json").c_str()));
    auto str = [&](const char *k) -> std::string {
        const json::Value *v = cfg.get(k);
        return v && v->type == json::Value::kString ? v->str : "";
    };
    if (str("model_type") != "qwen3")
        return refuse(dir, "config.json: model_type '%s' (a Qwen3 causal LM: qwen3)",
                      str("model_type"));
    if (const json::Value *a = cfg.get("hidden_act");
        a && (a->type != json::Value::kString || a->str != "silu"))
        return refuse(dir, "config.json: hidden_act is not silu%s", "");
    if (const json::Value *a = cfg.get("attention_bias");
        a && !(a->type == json::Value::kBool && !a->b))
        return refuse(dir, "config.json: attention_bias (bh07's experts have none)%s", "");
    if (const json::Value *a = cfg.get("rope_scaling"); a && a->type != json::Value::kNull)
        return refuse(dir, "config.json: rope_scaling (not in this build)%s", "");
    auto u32 = [&](const char *k, uint32_t dflt, uint32_t *out) -> Status {
        const json::Value *v = cfg.get(k);
        if (!v) {
            if (dflt == 0)
                return make_error(BH07_ERR_FORMAT, "%s/config.json: %s is missing", dir.c_str(), k);
            *out = dflt;
            return Status::Ok();
        }
        if (!v->is_number() || !(v->num >= 1) || v->num > 1e9 || v->num != std::floor(v->num))
            return make_error(BH07_ERR_FORMAT, "%s/config.json: %s is not a count", dir.c_str(), k);
        *out = uint32_t(v->num);
        return Status::Ok();
    };
    LlmParams &p = q->p;
    BH07_TRY(u32("hidden_size", 0, &p.und_dim));
    BH07_TRY(u32("intermediate_size", 0, &p.und_mlp));
    BH07_TRY(u32("num_hidden_layers", 0, &p.n_layers));
    BH07_TRY(u32("num_attention_heads", 0, &p.n_heads));
    BH07_TRY(u32("num_key_value_heads", p.n_heads, &p.n_kv_heads));
    BH07_TRY(u32("head_dim", p.n_heads ? p.und_dim / p.n_heads : 1, &p.head_dim));
    BH07_TRY(u32("vocab_size", 0, &p.vocab_size));
    p.rms_eps = 1e-6f, p.rope_theta = 1e6f;
    if (const json::Value *v = cfg.get("rms_norm_eps"); v && v->is_number())
        p.rms_eps = float(v->num);
    if (const json::Value *v = cfg.get("rope_theta"); v && v->is_number())
        p.rope_theta = float(v->num);

    std::vector<std::unique_ptr<SafetensorsFile>> files;
    BH07_TRY(open_safetensors_dir(dir, &files, &q->tensors));
    for (auto &f : files) as->shards.push_back(std::move(f));
    for (const auto &kv : q->tensors) {
        const std::string &n = kv.first;
        if (n == "lm_head.weight") continue;
        bool known = n == "model.embed_tokens.weight" || n == "model.norm.weight";
        if (starts(n, "model.layers.")) {
            const size_t dot = n.find('.', 13);
            const std::string rest = dot == std::string::npos ? "" : n.substr(dot + 1);
            static const std::set<std::string> kLayer = {
                "input_layernorm.weight",  "post_attention_layernorm.weight",
                "self_attn.q_proj.weight", "self_attn.k_proj.weight",
                "self_attn.v_proj.weight", "self_attn.o_proj.weight",
                "self_attn.q_norm.weight", "self_attn.k_norm.weight",
                "mlp.gate_proj.weight",    "mlp.up_proj.weight",
                "mlp.down_proj.weight"};
            known = kLayer.count(rest) > 0;
        }
        if (!known) return refuse(dir, "tensor %s is not part of the Qwen3 layout bh07 runs%s", n);
    }
    return Status::Ok();
}

// The understanding expert: Qwen3's names under language_model.; the action expert: the same
// modules with the _mot_gen suffix, its final norm language_model.model.norm_mot_gen.
void map_expert(const Qwen3 &q, bool action, Assembled *as) {
    for (const auto &kv : q.tensors) {
        std::string n = kv.first;
        if (n == "lm_head.weight" || (action && n == "model.embed_tokens.weight")) {
            as->notes.push_back("dropping " + n + (action ? " of the action expert's LM" : ""));
            continue;
        }
        if (action) {
            for (const char *m : {"input_layernorm", "post_attention_layernorm"}) {
                const size_t at = n.find(std::string(".") + m + ".");
                if (at != std::string::npos) n.insert(at + 1 + std::string(m).size(), "_mot_gen");
            }
            for (const char *m : {"q_proj", "k_proj", "v_proj", "o_proj", "q_norm", "k_norm"}) {
                const size_t at = n.find(std::string("self_attn.") + m + ".");
                if (at != std::string::npos) n.insert(at + 10 + std::string(m).size(), "_mot_gen");
            }
            const size_t mlp = n.find(".mlp.");
            if (mlp != std::string::npos) n.insert(mlp + 4, "_mot_gen");
            if (n == "model.norm.weight") n = "model.norm_mot_gen.weight";
        }
        as->tensors["language_model." + n] = kv.second;
    }
}

}  // namespace

Status assemble(const AssembleOptions &opt, Assembled *as) {
    if (opt.vision.empty() || opt.und.empty())
        return make_error(BH07_ERR_INVALID_ARGUMENT, "assemble needs --vision and --und");
    if (opt.tubelet < 1 || opt.tubelet > kMaxTubelet)
        return make_error(BH07_ERR_INVALID_ARGUMENT, "--tubelet %u (1 or 2)", opt.tubelet);
    HParams &hp = as->hp;
    hp.name = "bh07-assembled-h07";
    BH07_TRY(add_vision(opt, as));
    Qwen3 und;
    BH07_TRY(read_qwen3(opt.und, as, &und));
    hp.llm = und.p;
    hp.llm.act_dim = 1024, hp.llm.act_mlp = 3072;  // Qwen3-0.6B's, random
    map_expert(und, false, as);
    if (!opt.act.empty()) {
        Qwen3 act;
        BH07_TRY(read_qwen3(opt.act, as, &act));
        const LlmParams &a = act.p, &u = und.p;
        if (a.n_layers != u.n_layers || a.n_heads != u.n_heads || a.n_kv_heads != u.n_kv_heads ||
            a.head_dim != u.head_dim || a.rms_eps != u.rms_eps || a.rope_theta != u.rope_theta)
            return make_error(BH07_ERR_UNSUPPORTED,
                              "%s: the action expert must share the understanding expert's "
                              "layers (%u), heads (%u / %u kv), head size (%u), RMSNorm epsilon "
                              "and RoPE theta: one joint attention runs both",
                              opt.act.c_str(), u.n_layers, u.n_heads, u.n_kv_heads, u.head_dim);
        hp.llm.act_dim = a.und_dim, hp.llm.act_mlp = a.und_mlp;
        map_expert(act, true, as);
    }
    // The paper's H0.7 around them (DESIGN.md): its sequence, horizon, chunk and queries.
    hp.action_dim = hp.state_dim = 200;
    hp.chunk_len = opt.chunk, hp.n_latents = opt.latents;
    hp.n_views = opt.views, hp.n_frames = opt.frames;
    hp.default_steps = 4, hp.max_text_tokens = opt.max_text_tokens;
    hp.sequence = {Segment::kText, Segment::kObs, Segment::kState, Segment::kActions};
    if (hp.n_latents) hp.sequence.insert(hp.sequence.begin() + 3, Segment::kLatents);
    const std::string tok = opt.und + "/tokenizer.json";
    if (std::FILE *f = std::fopen(tok.c_str(), "rb")) {
        std::fclose(f);
        BH07_TRY(with_context(read_tokenizer_json(tok, &as->tokenizer), tok.c_str()));
        as->has_tokenizer = true;
    }
    return hp.validate();
}

}  // namespace bh07
