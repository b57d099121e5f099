#include "model/hparams.h"

#include "format/gguf.h"

namespace bh07 {

const char *const kArchitecture = "being-h07";

namespace {
const std::string P = "being-h07.";

struct U32Key {
    const char *key;
    uint32_t HParams::*top;
    uint32_t VitParams::*vit;
    uint32_t LlmParams::*llm;
};
// One table drives both read() and write(), so the two can never disagree.
const U32Key kU32Keys[] = {
    {"vit.image_size", nullptr, &VitParams::image_size, nullptr},
    {"vit.patch_size", nullptr, &VitParams::patch_size, nullptr},
    {"vit.embedding_length", nullptr, &VitParams::dim, nullptr},
    {"vit.block_count", nullptr, &VitParams::n_layers, nullptr},
    {"vit.head_count", nullptr, &VitParams::n_heads, nullptr},
    {"vit.feed_forward_length", nullptr, &VitParams::mlp_dim, nullptr},
    {"vit.pixel_shuffle", nullptr, &VitParams::shuffle, nullptr},
    {"vit.tubelet", nullptr, &VitParams::tubelet, nullptr},
    {"llm.block_count", nullptr, nullptr, &LlmParams::n_layers},
    {"llm.head_count", nullptr, nullptr, &LlmParams::n_heads},
    {"llm.head_count_kv", nullptr, nullptr, &LlmParams::n_kv_heads},
    {"llm.head_dim", nullptr, nullptr, &LlmParams::head_dim},
    {"llm.vocab_size", nullptr, nullptr, &LlmParams::vocab_size},
    {"llm.und.embedding_length", nullptr, nullptr, &LlmParams::und_dim},
    {"llm.und.feed_forward_length", nullptr, nullptr, &LlmParams::und_mlp},
    {"llm.act.embedding_length", nullptr, nullptr, &LlmParams::act_dim},
    {"llm.act.feed_forward_length", nullptr, nullptr, &LlmParams::act_mlp},
    {"action.dim", &HParams::action_dim, nullptr, nullptr},
    {"state.dim", &HParams::state_dim, nullptr, nullptr},
    {"action.chunk_length", &HParams::chunk_len, nullptr, nullptr},
    {"action.default_steps", &HParams::default_steps, nullptr, nullptr},
    {"latent.count", &HParams::n_latents, nullptr, nullptr},
    {"obs.view_count", &HParams::n_views, nullptr, nullptr},
    {"obs.frame_count", &HParams::n_frames, nullptr, nullptr},
    {"context.max_text_tokens", &HParams::max_text_tokens, nullptr, nullptr},
};

uint32_t *u32_field(HParams &h, const U32Key &k) {
    if (k.top) return &(h.*k.top);
    if (k.vit) return &(h.vit.*k.vit);
    return &(h.llm.*k.llm);
}
}  // namespace

const char *segment_name(Segment s) {
    switch (s) {
        case Segment::kText:
            return "text";
        case Segment::kObs:
            return "obs";
        case Segment::kState:
            return "state";
        case Segment::kLatents:
            return "latents";
        case Segment::kActions:
            return "actions";
    }
    return "?";
}

Status parse_sequence_template(const std::vector<std::string> &names, std::vector<Segment> *out) {
    std::vector<Segment> seq;
    for (const auto &n : names) {
        Segment s;
        if (n == "text")
            s = Segment::kText;
        else if (n == "obs")
            s = Segment::kObs;
        else if (n == "state")
            s = Segment::kState;
        else if (n == "latents")
            s = Segment::kLatents;
        else if (n == "actions")
            s = Segment::kActions;
        else
            return make_error(BH07_ERR_FORMAT, "sequence template: unknown segment '%s'",
                              n.c_str());
        for (Segment t : seq)
            if (t == s)
                return make_error(BH07_ERR_FORMAT, "sequence template: '%s' twice", n.c_str());
        seq.push_back(s);
    }
    *out = seq;
    return Status::Ok();
}

Status HParams::read(const gguf::File &f) {
    std::string arch;
    BH07_TRY(f.get_string("general.architecture", &arch));
    if (arch != kArchitecture)
        return make_error(BH07_ERR_FORMAT, "architecture is '%s', expected '%s'", arch.c_str(),
                          kArchitecture);
    if (f.find("general.name")) BH07_TRY(f.get_string("general.name", &name));
    for (const U32Key &k : kU32Keys) BH07_TRY(f.get_u32(P + k.key, u32_field(*this, k)));
    BH07_TRY(f.get_f32(P + "vit.layer_norm_epsilon", &vit.ln_eps));
    BH07_TRY(f.get_bool(P + "vit.use_cls", &vit.use_cls));
    BH07_TRY(f.get_bool(P + "vit.layer_scale", &vit.layer_scale));
    BH07_TRY(f.get_string(P + "vit.position_embedding", &vit.position_embedding));
    BH07_TRY(f.get_f32_array(P + "vit.image_mean", &vit.mean));
    BH07_TRY(f.get_f32_array(P + "vit.image_std", &vit.std));
    BH07_TRY(f.get_f32(P + "llm.rms_norm_epsilon", &llm.rms_eps));
    BH07_TRY(f.get_f32(P + "llm.rope.freq_base", &llm.rope_theta));
    BH07_TRY(f.get_f32(P + "connector.layer_norm_epsilon", &llm.connector_ln_eps));
    BH07_TRY(f.get_bool(P + "action.bidirectional", &action_bidirectional));
    std::vector<std::string> seq;
    BH07_TRY(f.get_string_array(P + "sequence.template", &seq));
    BH07_TRY(parse_sequence_template(seq, &sequence));
    return validate();
}

void HParams::write(gguf::Writer &w) const {
    w.add_string("general.architecture", kArchitecture);
    w.add_string("general.name", name);
    HParams copy = *this;
    for (const U32Key &k : kU32Keys) w.add_u32(P + k.key, *u32_field(copy, k));
    w.add_f32(P + "vit.layer_norm_epsilon", vit.ln_eps);
    w.add_bool(P + "vit.use_cls", vit.use_cls);
    w.add_bool(P + "vit.layer_scale", vit.layer_scale);
    w.add_string(P + "vit.position_embedding", vit.position_embedding);
    w.add_f32_array(P + "vit.image_mean", vit.mean);
    w.add_f32_array(P + "vit.image_std", vit.std);
    w.add_f32(P + "llm.rms_norm_epsilon", llm.rms_eps);
    w.add_f32(P + "llm.rope.freq_base", llm.rope_theta);
    w.add_f32(P + "connector.layer_norm_epsilon", llm.connector_ln_eps);
    w.add_bool(P + "action.bidirectional", action_bidirectional);
    std::vector<std::string> seq;
    for (Segment s : sequence) seq.push_back(segment_name(s));
    w.add_string_array(P + "sequence.template", seq);
}

Status HParams::validate() const {
    auto bad = [](const char *what) {
        return make_error(BH07_ERR_FORMAT, "model hyper-parameters: %s", what);
    };
    const uint32_t kBig = 1u << 20;
    if (vit.position_embedding != "learned")
        return make_error(BH07_ERR_UNSUPPORTED,
                          "vision position embedding '%s' is not in this build",
                          vit.position_embedding.c_str());
    if (vit.tubelet != 1)
        return make_error(BH07_ERR_UNSUPPORTED,
                          "vision tubelets of %u frames are not in this build", vit.tubelet);
    if (vit.patch_size == 0 || vit.image_size == 0 || vit.image_size % vit.patch_size != 0 ||
        vit.image_size > 4096)
        return bad("image size must be a multiple of the patch size (<= 4096)");
    if (vit.shuffle == 0 || vit.grid() % vit.shuffle != 0)
        return bad("the patch grid must divide by the pixel-shuffle factor");
    if (vit.dim == 0 || vit.n_heads == 0 || vit.dim % vit.n_heads != 0 || vit.dim > kBig)
        return bad("vision width must divide by its heads");
    if (vit.n_layers > 1024 || vit.mlp_dim == 0 || vit.mlp_dim > kBig)
        return bad("vision depth/MLP");
    if (vit.mean.size() != 3 || vit.std.size() != 3) return bad("image mean/std need 3 values");
    for (float s : vit.std)
        if (!(s > 0.0f)) return bad("image std must be positive");
    if (llm.n_layers == 0 || llm.n_layers > 1024) return bad("transformer layer count");
    if (llm.n_heads == 0 || llm.n_kv_heads == 0 || llm.n_heads % llm.n_kv_heads != 0)
        return bad("query heads must be a multiple of kv heads");
    if (llm.head_dim == 0 || llm.head_dim % 2 != 0 || llm.head_dim > 1024)
        return bad("head_dim must be even");
    if (llm.und_dim == 0 || llm.act_dim == 0 || llm.und_dim > kBig || llm.act_dim > kBig ||
        llm.und_mlp == 0 || llm.act_mlp == 0 || llm.und_mlp > kBig || llm.act_mlp > kBig)
        return bad("expert widths");
    if (llm.act_dim % 2 != 0) return bad("action width must be even (timestep sinusoid)");
    if (llm.vocab_size == 0 || llm.vocab_size > (1u << 24)) return bad("vocab size");
    if (!(llm.rope_theta > 1.0f) || !(llm.rms_eps > 0) || !(vit.ln_eps > 0) ||
        !(llm.connector_ln_eps > 0))
        return bad("rope theta / norm epsilons");
    if (action_dim == 0 || state_dim == 0 || action_dim > 65536 || state_dim > 65536)
        return bad("action/state width");
    if (chunk_len == 0 || chunk_len > 4096) return bad("chunk length");
    if (default_steps == 0 || default_steps > 1000) return bad("default steps (1..1000)");
    if (n_latents > 4096 || n_views == 0 || n_views > 64 || n_frames == 0 || n_frames > 256)
        return bad("latents / views / frames");
    if (max_text_tokens > 65536) return bad("max text tokens");
    // Bounds on the sequence a session plans (all slot arithmetic stays far inside int).
    if (vit.n_tokens() > 65536) return bad("more than 65536 vision tokens per frame");
    if (uint64_t(n_frames) * n_views * vit.tokens_per_frame() > (1u << 20))
        return bad("observation window over 2^20 tokens");
    bool has[5] = {false, false, false, false, false};
    for (Segment s : sequence) has[int(s)] = true;
    if (!has[int(Segment::kObs)] || !has[int(Segment::kState)] || !has[int(Segment::kActions)])
        return bad("sequence template needs obs, state and actions");
    if (sequence.back() != Segment::kActions) return bad("actions must be the last segment");
    if (has[int(Segment::kLatents)] != (n_latents > 0))
        return bad("sequence template has latents iff latent.count > 0");
    return Status::Ok();
}

}  // namespace bh07
