#include "model/hparams.h"

#include <cmath>

#include "base/half.h"
#include "format/gguf.h"
#include "text/utf8.h"

namespace bh07 {

// GGUF: an architecture name is [a-z0-9]+ and prefixes the model's own keys.
const char *const kArchitecture = "beingh07";
const char *const kTaskPlaceholder = "{task_description}";

namespace {
const std::string P = std::string(kArchitecture) + ".";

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

// An optional key naming one of two values: absent or `first` -> false, `second` -> true,
// anything else a FORMAT error.
Status optional_choice(const gguf::File &f, const char *key, const char *first, const char *second,
                       bool *is_second) {
    *is_second = false;
    if (!f.find(P + key)) return Status::Ok();
    std::string v;
    BH07_TRY(f.get_string(P + key, &v));
    if (v == second)
        *is_second = true;
    else if (v != first)
        return make_error(BH07_ERR_FORMAT, "%s '%.40s' (%s or %s)", key, v.c_str(), first, second);
    return Status::Ok();
}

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
        case Segment::kFixed:
            return "fixed";
    }
    return "?";
}

const char *vit_layout_name(VitLayout l) {
    return l == VitLayout::kVjepa21 ? "vjepa2.1" : "internvit";
}

const char *image_resize_name(ImageResize r) {
    return r == ImageResize::kShorterBicubicCrop ? "shorter_bicubic_crop" : "crop_bilinear";
}

Status parse_image_resize(const std::string &name, ImageResize *out) {
    for (ImageResize r : {ImageResize::kCropBilinear, ImageResize::kShorterBicubicCrop})
        if (name == image_resize_name(r)) {
            *out = r;
            return Status::Ok();
        }
    return make_error(BH07_ERR_UNSUPPORTED,
                      "image resize '%s' (this build: crop_bilinear, shorter_bicubic_crop)",
                      name.c_str());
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
        else if (n == "fixed")
            s = Segment::kFixed;
        else
            return make_error(BH07_ERR_FORMAT, "sequence template: unknown segment '%s'",
                              n.c_str());
        for (Segment t : seq)
            if (t == s && s != Segment::kFixed)
                return make_error(BH07_ERR_FORMAT, "sequence template: '%s' twice", n.c_str());
        seq.push_back(s);
    }
    *out = seq;
    return Status::Ok();
}

Status HParams::read(const gguf::File &f) {
    std::string arch;
    BH07_TRY(f.get_string("general.architecture", &arch));
    if (arch == "being-h07")  // the name before GGUF's [a-z0-9]+ rule was followed
        return make_error(BH07_ERR_FORMAT,
                          "this file was written by an older bh07-convert (architecture "
                          "'being-h07', long tensor names): convert the checkpoint again");
    if (arch != kArchitecture)
        return make_error(BH07_ERR_FORMAT, "architecture is '%s', expected '%s'", arch.c_str(),
                          kArchitecture);
    if (f.find("general.name")) BH07_TRY(f.get_string("general.name", &name));
    for (const U32Key &k : kU32Keys) BH07_TRY(f.get_u32(P + k.key, u32_field(*this, k)));
    BH07_TRY(f.get_f32(P + "vit.layer_norm_epsilon", &vit.ln_eps));
    BH07_TRY(f.get_bool(P + "vit.use_cls", &vit.use_cls));
    BH07_TRY(f.get_bool(P + "vit.layer_scale", &vit.layer_scale));
    BH07_TRY(f.get_string(P + "vit.position_embedding", &vit.position_embedding));
    // Optional vision keys (files before the V-JEPA layout have none of them).
    bool second = false;
    BH07_TRY(optional_choice(f, "vit.layout", "internvit", "vjepa2.1", &second));
    vit.layout = second ? VitLayout::kVjepa21 : VitLayout::kInternVit;
    vit.modality_embedding = vit.final_norm = false;
    vit.rope_grid = 0;
    vit.rope_theta = 1e4f;
    if (f.find(P + "vit.modality_embedding"))
        BH07_TRY(f.get_bool(P + "vit.modality_embedding", &vit.modality_embedding));
    if (f.find(P + "vit.final_norm")) BH07_TRY(f.get_bool(P + "vit.final_norm", &vit.final_norm));
    if (f.find(P + "vit.rope.reference_grid"))
        BH07_TRY(f.get_u32(P + "vit.rope.reference_grid", &vit.rope_grid));
    if (f.find(P + "vit.rope.freq_base"))
        BH07_TRY(f.get_f32(P + "vit.rope.freq_base", &vit.rope_theta));
    std::string resize;
    BH07_TRY(f.get_string(P + "vit.image_resize", &resize));
    BH07_TRY(parse_image_resize(resize, &vit.resize));
    BH07_TRY(f.get_f32_array(P + "vit.image_mean", &vit.mean));
    BH07_TRY(f.get_f32_array(P + "vit.image_std", &vit.std));
    BH07_TRY(f.get_f32(P + "llm.rms_norm_epsilon", &llm.rms_eps));
    BH07_TRY(f.get_f32(P + "llm.rope.freq_base", &llm.rope_theta));
    BH07_TRY(f.get_f32(P + "connector.layer_norm_epsilon", &llm.connector_ln_eps));
    BH07_TRY(f.get_bool(P + "action.bidirectional", &action_bidirectional));
    std::vector<std::string> seq;
    BH07_TRY(f.get_string_array(P + "sequence.template", &seq));
    BH07_TRY(parse_sequence_template(seq, &sequence));
    // Optional keys (files before fixed runs have none of them).
    fixed.clear();
    if (f.find(P + "sequence.fixed_lengths")) {
        std::vector<int32_t> lengths, tokens;
        BH07_TRY(f.get_i32_array(P + "sequence.fixed_lengths", &lengths));
        BH07_TRY(f.get_i32_array(P + "sequence.fixed_tokens", &tokens));
        size_t at = 0;
        for (int32_t n : lengths) {
            if (n < 1 || size_t(n) > tokens.size() - at)
                return make_error(BH07_ERR_FORMAT,
                                  "sequence.fixed_lengths do not add up to sequence.fixed_tokens");
            fixed.emplace_back(tokens.begin() + long(at), tokens.begin() + long(at + size_t(n)));
            at += size_t(n);
        }
        if (at != tokens.size())
            return make_error(BH07_ERR_FORMAT,
                              "sequence.fixed_lengths do not add up to sequence.fixed_tokens");
    }
    BH07_TRY(optional_choice(f, "sequence.obs_order", "frame_major", "view_major", &second));
    obs_order = second ? ObsOrder::kViewMajor : ObsOrder::kFrameMajor;
    rtc_max_delay = 0;
    if (f.find(P + "action.rtc_max_delay"))
        BH07_TRY(f.get_u32(P + "action.rtc_max_delay", &rtc_max_delay));
    time_buckets = 1000;
    if (f.find(P + "action.time_buckets"))
        BH07_TRY(f.get_u32(P + "action.time_buckets", &time_buckets));
    BH07_TRY(optional_choice(f, "action.prefix_time_bucket", "exact", "bf16", &second));
    prefix_bucket = second ? PrefixBucket::kBf16 : PrefixBucket::kExact;
    camera_names.clear();
    if (f.find(P + "obs.camera_names"))
        BH07_TRY(f.get_string_array(P + "obs.camera_names", &camera_names));
    mpg = MpgParams();
    if (f.find(P + "mpg.lambda")) {
        mpg.present = true;
        BH07_TRY(f.get_f32(P + "mpg.lambda", &mpg.lambda));
        BH07_TRY(f.get_u32(P + "mpg.projection_count", &mpg.projections));
        BH07_TRY(f.get_u32(P + "mpg.refinement_iters", &mpg.refinement_iters));
        BH07_TRY(f.get_f32(P + "mpg.gate_temperature", &mpg.temperature));
        BH07_TRY(f.get_f32(P + "mpg.layer_norm_epsilon", &mpg.ln_eps));
    }
    instruction_template = kTaskPlaceholder;
    if (f.find(P + "sequence.instruction_template"))
        BH07_TRY(f.get_string(P + "sequence.instruction_template", &instruction_template));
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
    w.add_string(P + "vit.layout", vit_layout_name(vit.layout));
    w.add_bool(P + "vit.modality_embedding", vit.modality_embedding);
    w.add_bool(P + "vit.final_norm", vit.final_norm);
    w.add_u32(P + "vit.rope.reference_grid", vit.rope_grid);
    w.add_f32(P + "vit.rope.freq_base", vit.rope_theta);
    w.add_string(P + "vit.image_resize", image_resize_name(vit.resize));
    w.add_f32_array(P + "vit.image_mean", vit.mean);
    w.add_f32_array(P + "vit.image_std", vit.std);
    w.add_f32(P + "llm.rms_norm_epsilon", llm.rms_eps);
    w.add_f32(P + "llm.rope.freq_base", llm.rope_theta);
    w.add_f32(P + "connector.layer_norm_epsilon", llm.connector_ln_eps);
    w.add_bool(P + "action.bidirectional", action_bidirectional);
    std::vector<std::string> seq;
    for (Segment s : sequence) seq.push_back(segment_name(s));
    w.add_string_array(P + "sequence.template", seq);
    std::vector<int32_t> lengths, tokens;
    for (const auto &run : fixed) {
        lengths.push_back(int32_t(run.size()));
        tokens.insert(tokens.end(), run.begin(), run.end());
    }
    w.add_i32_array(P + "sequence.fixed_lengths", lengths);
    w.add_i32_array(P + "sequence.fixed_tokens", tokens);
    w.add_string(P + "sequence.obs_order",
                 obs_order == ObsOrder::kViewMajor ? "view_major" : "frame_major");
    w.add_string(P + "sequence.instruction_template", instruction_template);
    w.add_u32(P + "action.time_buckets", time_buckets);
    if (rtc_max_delay) w.add_u32(P + "action.rtc_max_delay", rtc_max_delay);
    w.add_string(P + "action.prefix_time_bucket",
                 prefix_bucket == PrefixBucket::kBf16 ? "bf16" : "exact");
    if (!camera_names.empty()) w.add_string_array(P + "obs.camera_names", camera_names);
    if (mpg.present) {
        w.add_f32(P + "mpg.lambda", mpg.lambda);
        w.add_u32(P + "mpg.projection_count", mpg.projections);
        w.add_u32(P + "mpg.refinement_iters", mpg.refinement_iters);
        w.add_f32(P + "mpg.gate_temperature", mpg.temperature);
        w.add_f32(P + "mpg.layer_norm_epsilon", mpg.ln_eps);
    }
}

int32_t HParams::time_bucket(uint32_t i, uint32_t n, bool on_prefix_path) const {
    if (on_prefix_path && prefix_bucket == PrefixBucket::kBf16) {
        const float t = bf16_to_f32(f32_to_bf16(float(double(i) / double(n))));
        return int32_t(bf16_to_f32(f32_to_bf16(t * float(time_buckets))));  // .long() truncates
    }
    // int(i / float(n) * buckets) in double, as the official plain path; for 1000 buckets this
    // is floor(1000 i / n) for every n up to BH07_MAX_STEPS.
    return int32_t(double(i) / double(n) * double(time_buckets));
}

// The vision features each layout has: InternViT is an image model with a learned position table;
// V-JEPA 2.1 has 3-D RoPE, no CLS and no layer scale. Any other mix has no official tensor names.
Status HParams::validate_vit() const {
    auto unsupported = [&](const char *what) {
        return make_error(BH07_ERR_UNSUPPORTED, "vision layout '%s' %s (not in this build)",
                          vit_layout_name(vit.layout), what);
    };
    const bool rope = vit.position_embedding == "rope3d";
    if (!rope && vit.position_embedding != "learned")
        return make_error(BH07_ERR_UNSUPPORTED,
                          "vision position embedding '%.40s' is not in this build (learned, "
                          "rope3d)",
                          vit.position_embedding.c_str());
    if (vit.tubelet < 1 || vit.tubelet > kMaxTubelet)
        return make_error(BH07_ERR_UNSUPPORTED, "vision tubelets of %u frames (1 .. %u)",
                          vit.tubelet, kMaxTubelet);
    if (n_frames % vit.tubelet != 0)
        return make_error(BH07_ERR_FORMAT,
                          "model hyper-parameters: %u frames per view do not divide into "
                          "tubelets of %u",
                          n_frames, vit.tubelet);
    if (vit.layout == VitLayout::kInternVit) {
        if (rope) return unsupported("with rotary positions");
        if (vit.tubelet != 1) return unsupported("with tubelets");
        if (vit.modality_embedding || vit.final_norm || vit.rope_grid)
            return unsupported("with a modality embedding, a final norm or a rotary grid");
        return Status::Ok();
    }
    if (!rope) return unsupported("with learned positions");
    if (vit.use_cls || vit.layer_scale) return unsupported("with a CLS token or layer scale");
    if (vit.n_heads == 0 || vit.rope_axis_dims() < 2)
        return make_error(BH07_ERR_FORMAT,
                          "model hyper-parameters: rotary positions need a vision head of at "
                          "least 6 dimensions");
    if (vit.rope_grid == 1 || vit.rope_grid > BH07_MAX_IMAGE_SIZE ||
        (vit.rope_grid != 0 && vit.patch_size != 0 && vit.grid() < 2))
        return make_error(BH07_ERR_FORMAT,
                          "model hyper-parameters: vit.rope.reference_grid %u (0, or 2 .. %u "
                          "with a patch grid of at least 2)",
                          vit.rope_grid, BH07_MAX_IMAGE_SIZE);
    if (!std::isfinite(vit.rope_theta) || vit.rope_theta <= 1.0f || vit.rope_theta > 1e9f)
        return make_error(BH07_ERR_FORMAT,
                          "model hyper-parameters: vision rope theta must lie in (1, 1e9]");
    return Status::Ok();
}

uint64_t HParams::sequence_slots(uint32_t text_tokens) const {
    uint64_t n = 0;
    for (const auto &run : fixed) n += run.size();
    for (Segment g : sequence) {
        switch (g) {
            case Segment::kText:
                n += text_tokens;
                break;
            case Segment::kObs:
                n += uint64_t(window_tubelets()) * n_views * vit.tokens_per_frame();
                break;
            case Segment::kState:
                n += 1;
                break;
            case Segment::kLatents:
                n += n_latents;
                break;
            case Segment::kActions:
                n += chunk_len;
                break;
            case Segment::kFixed:
                break;  // counted above
        }
    }
    return n;
}

// Every size is bounded before any product is formed, and products are formed in 64 bits, so no
// later arithmetic on them (in uint32_t, int or size_t) can wrap. Values outside what the format
// means are FORMAT errors; meaningful values beyond this build's maxima are UNSUPPORTED.
Status HParams::validate() const {
    auto bad = [](const char *what) {
        return make_error(BH07_ERR_FORMAT, "model hyper-parameters: %s", what);
    };
    struct Bound {
        const char *name;
        uint64_t value, min, max;
    };
    const Bound bounds[] = {
        {"vit.image_size", vit.image_size, 1, BH07_MAX_IMAGE_SIZE},
        {"vit.patch_size", vit.patch_size, 1, BH07_MAX_IMAGE_SIZE},
        {"vit.embedding_length", vit.dim, 1, BH07_MAX_WIDTH},
        {"vit.block_count", vit.n_layers, 0, BH07_MAX_LAYERS},
        {"vit.head_count", vit.n_heads, 1, BH07_MAX_HEADS},
        {"vit.feed_forward_length", vit.mlp_dim, 1, BH07_MAX_MLP},
        {"vit.pixel_shuffle", vit.shuffle, 1, 16},
        {"llm.block_count", llm.n_layers, 1, BH07_MAX_LAYERS},
        {"llm.head_count", llm.n_heads, 1, BH07_MAX_HEADS},
        {"llm.head_count_kv", llm.n_kv_heads, 1, BH07_MAX_HEADS},
        {"llm.head_dim", llm.head_dim, 2, BH07_MAX_HEAD_DIM},
        {"llm.vocab_size", llm.vocab_size, 1, BH07_MAX_VOCAB},
        {"llm.und.embedding_length", llm.und_dim, 1, BH07_MAX_WIDTH},
        {"llm.und.feed_forward_length", llm.und_mlp, 1, BH07_MAX_MLP},
        {"llm.act.embedding_length", llm.act_dim, 2, BH07_MAX_WIDTH},
        {"llm.act.feed_forward_length", llm.act_mlp, 1, BH07_MAX_MLP},
        {"action.dim", action_dim, 1, BH07_MAX_ACTION_DIM},
        {"state.dim", state_dim, 1, BH07_MAX_ACTION_DIM},
        {"action.chunk_length", chunk_len, 1, BH07_MAX_CHUNK},
        {"action.default_steps", default_steps, 1, BH07_MAX_STEPS},
        {"action.time_buckets", time_buckets, 1, 1000000},
        {"action.rtc_max_delay", rtc_max_delay, 0, chunk_len},
        {"latent.count", n_latents, 0, BH07_MAX_LATENTS},
        {"obs.view_count", n_views, 1, BH07_MAX_VIEWS},
        {"obs.frame_count", n_frames, 1, BH07_MAX_FRAMES},
        {"context.max_text_tokens", max_text_tokens, 0, BH07_MAX_TEXT_TOKENS},
    };
    for (const Bound &b : bounds) {
        if (b.value < b.min)
            return make_error(BH07_ERR_FORMAT, "model hyper-parameters: %s is %llu (at least %llu)",
                              b.name, (unsigned long long)b.value, (unsigned long long)b.min);
        if (b.value > b.max)
            return make_error(BH07_ERR_UNSUPPORTED,
                              "model hyper-parameters: %s is %llu, this build takes at most %llu",
                              b.name, (unsigned long long)b.value, (unsigned long long)b.max);
    }
    BH07_TRY(validate_vit());
    if (vit.image_size % vit.patch_size != 0)
        return bad("image size must be a multiple of the patch size");
    if (vit.grid() % vit.shuffle != 0)
        return bad("the patch grid must divide by the pixel-shuffle factor");
    if (vit.n_patches() > BH07_MAX_FRAME_PATCHES)
        return make_error(BH07_ERR_UNSUPPORTED, "%u vision patches per frame (at most %u)",
                          vit.n_patches(), BH07_MAX_FRAME_PATCHES);
    if (vit.dim % vit.n_heads != 0) return bad("vision width must divide by its heads");
    if (uint64_t(vit.shuffled_dim()) > BH07_MAX_MLP) return bad("pixel-shuffled width");
    if (llm.n_heads % llm.n_kv_heads != 0) return bad("query heads must be a multiple of kv heads");
    if (llm.head_dim % 2 != 0) return bad("head_dim must be even");
    if (llm.act_dim % 2 != 0) return bad("action width must be even (timestep sinusoid)");
    if (uint64_t(llm.n_heads) * llm.head_dim > BH07_MAX_MLP)
        return make_error(BH07_ERR_UNSUPPORTED, "query width %llu (heads x head_dim) over %u",
                          (unsigned long long)(uint64_t(llm.n_heads) * llm.head_dim), BH07_MAX_MLP);
    // Floats: finite and in the range their meaning allows (a NaN mean or a 1e-45 std would pass
    // every later step and poison every output).
    auto in_range = [](float v, float lo, float hi) {
        return std::isfinite(v) && v >= lo && v <= hi;
    };
    if (!in_range(vit.ln_eps, 1e-12f, 1.0f) || !in_range(llm.rms_eps, 1e-12f, 1.0f) ||
        !in_range(llm.connector_ln_eps, 1e-12f, 1.0f))
        return bad("norm epsilons must lie in [1e-12, 1]");
    if (!in_range(llm.rope_theta, 1.0f + 1e-6f, 1e9f))
        return bad("rope theta must lie in (1, 1e9]");
    if (vit.mean.size() != 3 || vit.std.size() != 3) return bad("image mean/std need 3 values");
    for (int c = 0; c < 3; ++c)
        if (!in_range(vit.mean[c], -16.0f, 16.0f) || !in_range(vit.std[c], 1e-4f, 1e4f))
            return bad("image mean must lie in [-16, 16] and std in [1e-4, 1e4]");
    // Sequence sizes (the planned slots must also fit the largest session a caller may ask for).
    const uint64_t obs = uint64_t(window_tubelets()) * n_views * vit.tokens_per_frame();
    if (obs > BH07_MAX_OBS_TOKENS)
        return make_error(BH07_ERR_UNSUPPORTED, "observation window of %llu tokens (at most %u)",
                          (unsigned long long)obs, BH07_MAX_OBS_TOKENS);
    if (!camera_names.empty()) {
        if (camera_names.size() != n_views) return bad("obs.camera_names must name every view");
        for (const std::string &c : camera_names) {
            size_t at = 0;
            if (c.empty() || c.size() > 64 ||
                utf8_decode(reinterpret_cast<const uint8_t *>(c.data()), c.size(), nullptr, 0,
                            &at) < 0)
                return bad("a camera name is empty, over 64 bytes or not UTF-8");
        }
    }
    if (mpg.present) {
        if (!in_range(mpg.lambda, -1e3f, 1e3f) || !in_range(mpg.temperature, 1e-3f, 1e6f) ||
            !in_range(mpg.ln_eps, 1e-12f, 1.0f))
            return bad(
                "mpg.lambda must lie in [-1e3, 1e3], the gate temperature in [1e-3, 1e6] "
                "and the layer-norm epsilon in [1e-12, 1]");
        if (mpg.projections < 1 || mpg.projections > kMaxMpgProjections ||
            mpg.refinement_iters > kMaxMpgIters)
            return make_error(BH07_ERR_UNSUPPORTED,
                              "MPG with %u projections and %u refinement passes (1 .. %u and at "
                              "most %u)",
                              mpg.projections, mpg.refinement_iters, kMaxMpgProjections,
                              kMaxMpgIters);
    }
    if (sequence.size() > kMaxSegments) return bad("sequence template of more than 32 segments");
    size_t n_fixed = 0, fixed_tokens = 0;
    for (Segment s : sequence) n_fixed += s == Segment::kFixed;
    if (n_fixed != fixed.size())
        return bad("sequence template's fixed entries and sequence.fixed_lengths disagree");
    for (const auto &run : fixed) {
        fixed_tokens += run.size();
        for (int32_t id : run)
            if (id < 0 || uint32_t(id) >= llm.vocab_size)
                return bad("a fixed token id lies outside the vocabulary");
    }
    if (fixed_tokens > kMaxFixedTokens)
        return make_error(BH07_ERR_UNSUPPORTED, "fixed template tokens: %zu (at most %zu)",
                          fixed_tokens, kMaxFixedTokens);
    const size_t placeholder = instruction_template.find(kTaskPlaceholder);
    if (instruction_template.size() > kMaxInstructionTemplate || placeholder == std::string::npos ||
        instruction_template.find(kTaskPlaceholder, placeholder + 1) != std::string::npos)
        return bad(
            "sequence.instruction_template must hold {task_description} once, in at most "
            "4096 bytes");
    size_t bad_at = 0;
    if (utf8_decode(reinterpret_cast<const uint8_t *>(instruction_template.data()),
                    instruction_template.size(), nullptr, 0, &bad_at) < 0)
        return bad("sequence.instruction_template is not UTF-8");
    bool has[6] = {false, false, false, false, false, false};
    for (Segment s : sequence) has[int(s)] = true;
    if (!has[int(Segment::kObs)] || !has[int(Segment::kState)] || !has[int(Segment::kActions)])
        return bad("sequence template needs obs, state and actions");
    if (sequence.back() != Segment::kActions) return bad("actions must be the last segment");
    if (has[int(Segment::kLatents)] != (n_latents > 0))
        return bad("sequence template has latents iff latent.count > 0");
    if (sequence_slots(max_text_tokens) > BH07_MAX_SEQUENCE)
        return make_error(BH07_ERR_UNSUPPORTED, "a sequence of %llu slots (at most %u)",
                          (unsigned long long)sequence_slots(max_text_tokens), BH07_MAX_SEQUENCE);
    return Status::Ok();
}

}  // namespace bh07
