#include "session/session.h"

#include <algorithm>
#include <cmath>
#include <cstring>

#include "core/attention.h"
#include "core/cpu.h"
#include "core/finite.h"
#include "core/gemm.h"
#include "core/ops.h"
#include "core/rng.h"
#include "core/thread_pool.h"
#include "model/image_preprocess.h"

namespace bh07 {

namespace {
constexpr int kMaskBlock = 32;  // attention block: slots per mask block
constexpr int kTextBytesPerToken = BH07_TEXT_BYTES_PER_TOKEN;

// Caller inputs (state, noise, prefix): finite and within BH07_MAX_INPUT_MAGNITUDE. Returns the
// index of the first bad value, or n.
size_t first_bad_input(const float *x, size_t n) {
    for (size_t i = 0; i < n; ++i)
        if (!(std::fabs(x[i]) <= BH07_MAX_INPUT_MAGNITUDE)) return i;  // NaN fails too
    return n;
}

// The prefix checks both sampling calls make before reading a prefix of prefix_len rows.
Status check_prefix(const float *prefix, uint32_t prefix_len, size_t T) {
    if (prefix_len > T)
        return make_error(BH07_ERR_INVALID_ARGUMENT, "prefix_len %u exceeds chunk_len %zu",
                          prefix_len, T);
    if (prefix_len > 0 && prefix == nullptr)
        return make_error(BH07_ERR_INVALID_ARGUMENT, "prefix is NULL with prefix_len %u",
                          prefix_len);
    return Status::Ok();
}
}  // namespace

Status Session::layout(int n_threads, uint32_t max_text_tokens, uint32_t attention) {
    const HParams &hp = model_.hp();
    if (attention > BH07_ATTENTION_BF16)
        return make_error(BH07_ERR_INVALID_ARGUMENT, "attention %u (0 auto, 1 f32, 2 bf16)",
                          attention);
    if (n_threads < 0 || n_threads > BH07_MAX_THREADS)
        return make_error(BH07_ERR_INVALID_ARGUMENT, "n_threads %d (0 .. %d)", n_threads,
                          BH07_MAX_THREADS);
    if (n_threads == 0) {
        n_threads = ThreadPool::usable_cores();
        if (n_threads > BH07_MAX_THREADS) n_threads = BH07_MAX_THREADS;
    }
    if (max_text_tokens > BH07_MAX_TEXT_TOKENS)
        return make_error(BH07_ERR_INVALID_ARGUMENT, "max_text_tokens %u (at most %u)",
                          max_text_tokens, BH07_MAX_TEXT_TOKENS);
    n_threads_ = n_threads;
    bool has_text = false;
    for (Segment g : hp.sequence) has_text |= g == Segment::kText;
    max_text_ = has_text ? (max_text_tokens ? max_text_tokens : hp.max_text_tokens) : 0;
    if (hp.sequence_slots(max_text_) > BH07_MAX_SEQUENCE)
        return make_error(BH07_ERR_INVALID_ARGUMENT,
                          "max_text_tokens %u makes a sequence of %llu slots (at most %u)",
                          max_text_, (unsigned long long)hp.sequence_slots(max_text_),
                          BH07_MAX_SEQUENCE);

    // Slot layout from the template (every length is bounded by validate(): ints cannot wrap).
    const int tpf = int(hp.vit.tokens_per_frame());
    int at = 0, fixed_run = 0, fixed_tokens = 0;
    bool dynamic_seen = false;
    n_spans_ = 0;
    for (Segment g : hp.sequence) {
        Span sp{g, at, 0, -1};
        switch (g) {
            case Segment::kText:
                sp.len = int(max_text_);
                text_begin_ = at;
                text_len_ = sp.len;
                break;
            case Segment::kObs:
                sp.len = int(hp.window_tubelets() * hp.n_views) * tpf;
                dynamic_seen = true;
                break;
            case Segment::kState:
                sp.len = 1;
                dynamic_seen = true;
                break;
            case Segment::kLatents:
                sp.len = int(hp.n_latents);
                break;
            case Segment::kActions:
                sp.len = int(hp.chunk_len);
                action_begin_ = at;
                break;
            case Segment::kFixed:
                sp.fixed = fixed_run;
                sp.len = int(hp.fixed[size_t(fixed_run++)].size());
                fixed_tokens += sp.len;
                break;
        }
        spans_[n_spans_++] = sp;
        at += sp.len;
        if (!dynamic_seen) static_end_ = at;
    }
    n_slots_ = at;
    // AUTO: bf16 operands where the transformer's matrices are block-quantised, whose products
    // already round every activation to 8 bits; f32 for f32, f16 and bf16 weights.
    const WeightKernels *wk = weight_kernels(
        model_.w().layers.empty() ? WeightType::kF32 : model_.w().layers[0].und.q.w.type);
    const bool want = attention == BH07_ATTENTION_BF16 ||
                      (attention == BH07_ATTENTION_AUTO && wk && wk->quantised);
    attention_bf16_ = want && bf16_attention_available(int(hp.llm.n_heads), int(hp.llm.n_kv_heads),
                                                       int(hp.llm.head_dim), n_slots_);
    max_und_rows_ = int(max_text_) + int(hp.window_tubelets() * hp.n_views) * tpf +
                    int(hp.n_latents) + fixed_tokens;
    max_act_rows_ = int(hp.chunk_len) > 1 ? int(hp.chunk_len) : 1;
    max_text_bytes_ = model_.tokenizer() ? size_t(kTextBytesPerToken) * max_text_ : 0;
    template_task_at_ = hp.instruction_template.find(kTaskPlaceholder);  // validate(): present
    return Status::Ok();
}

Status Session::estimate(const Model &model, int n_threads, uint32_t max_text_tokens,
                         SessionPlan *out, uint32_t attention) {
    Session s(model);  // on the stack: planning takes no memory
    BH07_TRY(s.layout(n_threads, max_text_tokens, attention));
    Arena counting;
    s.plan(counting);
    counting.plan_scratch();
    SessionPlan p;
    p.arena_bytes = counting.used();
    p.n_threads = s.n_threads_;
    p.max_text_tokens = s.max_text_;
    p.n_slots = uint32_t(s.n_slots_);
    p.attention_bf16 = s.attention_bf16_;
    estimate_work(model.hp(), s.max_text_, &p.work);
    *out = p;
    return Status::Ok();
}

Status Session::create(const Model &model, int n_threads, uint32_t max_text_tokens,
                       std::unique_ptr<Session> *out, void *memory, size_t memory_bytes,
                       uint32_t attention) {
    const HParams &hp = model.hp();
    if (memory && reinterpret_cast<uintptr_t>(memory) % Arena::kAlign != 0)
        return make_error(BH07_ERR_INVALID_ARGUMENT,
                          "the caller's arena must be aligned to %zu bytes", Arena::kAlign);
    std::unique_ptr<Session> s(new Session(model));
    BH07_TRY(s->layout(n_threads, max_text_tokens, attention));
    Arena counting;  // same carving code, no memory: gives the exact size
    s->plan(counting);
    counting.plan_scratch();
    if (memory) {
        if (memory_bytes < counting.used())
            return make_error(BH07_ERR_CAPACITY,
                              "the caller's arena has %zu bytes, the session needs %zu",
                              memory_bytes, counting.used());
        s->arena_.adopt(memory, memory_bytes);
    } else if (!s->arena_.allocate(counting.used())) {
        return make_error(BH07_ERR_OUT_OF_MEMORY, "cannot allocate the session arena (%zu bytes)",
                          counting.used());
    }
    s->arena_.use_plan(counting);
    s->plan(s->arena_);

    MaskLayout ml;
    ml.n_slots = s->n_slots_;
    ml.variable_begin = s->text_begin_;
    ml.variable_end = s->text_begin_ + s->text_len_;
    ml.action_begin = s->action_begin_;
    ml.action_end = ml.action_begin + int(hp.chunk_len);
    ml.action_bidirectional = hp.action_bidirectional;
    BH07_TRY(s->mask_.build(ml, kMaskBlock));
    s->pool_.reset(new ThreadPool(s->n_threads_));

    rope_table(s->rope_cos_, s->rope_sin_, s->n_slots_, int(hp.llm.head_dim), hp.llm.rope_theta);
    (void)kernel_path_name();  // decide the kernel path now, not inside the control loop
    BH07_TRY(s->reset());
    *out = std::move(s);
    return Status::Ok();
}

void Session::plan(Arena &a) {
    const HParams &hp = model_.hp();
    const int Hu = int(hp.llm.und_dim), Ha = int(hp.llm.act_dim), threads = n_threads_;
    const size_t T = hp.chunk_len, A = hp.action_dim;
    // The timeline of the scratch buffers (core/arena.h): a push_image in step kImage, a forward
    // or sample in the steps after it (the layers', then the whole call's). Calls never overlap,
    // so one call's scratch shares memory with another's; within a layer, the MLP's with the
    // attention's.
    const int kImage = 0, kLayers = 1, kCall = kLayers + kMotSteps;
    vision_.plan(a, hp, threads, kImage);
    resize_.plan(a, hp.vit);
    mot_.plan(a, hp, max_und_rows_, max_act_rows_, n_slots_, threads, kLayers);
    heads_.plan(a, hp, max_act_rows_);
    mpg_.plan(a, hp);
    size_t at = a.used();
    kv_.plan(a, hp, n_slots_, attention_bf16_);
    breakdown_.kv_cache = a.used() - at;
    at = a.used();
    frames_ = a.take<float>(size_t(hp.n_views) * hp.n_frames * hp.vit.tokens_per_frame() * Hu);
    frame_new_ = a.take_scratch<float>(size_t(hp.vit.tokens_per_frame()) * Hu, kImage, kImage);
    const size_t image = size_t(3) * hp.vit.image_size * hp.vit.image_size;
    history_ = a.take<float>(size_t(hp.n_views) * (hp.vit.tubelet - 1) * image);
    breakdown_.window = a.used() - at;
    // The residual streams live through a whole forward or sample (every layer's steps).
    x_und_ = a.take_scratch<float>(size_t(max_und_rows_) * Hu, kLayers, kCall);
    x_act_ = a.take_scratch<float>(size_t(max_act_rows_) * Ha, kLayers, kCall);
    und_slots_ = a.take<int32_t>(size_t(max_und_rows_));
    act_slots_ = a.take<int32_t>(size_t(max_act_rows_));
    positions_ = a.take<int32_t>(size_t(n_slots_));
    key_present_ = a.take<uint8_t>(size_t(n_slots_));
    rope_cos_ = a.take<float>(size_t(n_slots_) * hp.llm.head_dim / 2);
    rope_sin_ = a.take<float>(size_t(n_slots_) * hp.llm.head_dim / 2);
    text_ = a.take<int32_t>(max_text_ ? max_text_ : 1);
    if (max_text_bytes_) {  // push_text: the template around the caller's text, then its ids
        const size_t bytes = max_text_bytes_ + hp.instruction_template.size();
        text_bytes_ = a.take<char>(bytes);
        text_new_ = a.take<int32_t>(max_text_);
        tok_.plan(a, bytes);
    }
    state_ = a.take<float>(hp.state_dim);
    if (!model_.embodiments().empty()) {
        native_state_ = a.take<float>(hp.state_dim);
        native_chunk_ = a.take<float>(T * A);
        native_prefix_ = a.take<float>(T * A);
    }
    latents_ = a.take<float>(size_t(hp.n_latents ? hp.n_latents : 1) * Hu);
    x_t_ = a.take<float>(T * A);
    velocity_ = a.take<float>(T * A);
    bucket_ = a.take<int32_t>(T);
    frames_pushed_ = a.take<uint32_t>(hp.n_views);
    frame_head_ = a.take<uint32_t>(hp.n_views);
    if (model_.converts_activations()) {  // the largest product any pass makes
        const VitParams &v = hp.vit;
        const LlmParams &l = hp.llm;
        int rows = std::max({int(v.n_tokens()), max_und_rows_, max_act_rows_ + 1});
        int cols = int(std::max({v.dim, v.mlp_dim, v.shuffled_dim(), v.patch_inputs(), l.und_dim,
                                 l.und_mlp, l.act_dim, l.act_mlp, 2 * l.act_dim,
                                 l.n_heads * l.head_dim, hp.state_dim, hp.action_dim}));
        act_q_bytes_ = activation_scratch_bytes(rows, cols);
        act_q_ = a.take<uint8_t>(act_q_bytes_);
    }
    breakdown_.scratch = a.scratch_bytes();
    breakdown_.scratch_unshared = a.scratch_requested();
}

void Session::update_positions() {
    const int t0 = text_begin_, t1 = text_begin_ + text_len_;
    int pos = 0;
    for (int slot = 0; slot < n_slots_; ++slot) {
        bool present = slot < t0 || slot >= t1 || slot - t0 < int(n_text_);
        key_present_[slot] = present ? 1 : 0;
        positions_[slot] = present ? pos++ : 0;
    }
}

Status Session::reset() {
    const HParams &hp = model_.hp();
    n_text_ = 0;
    has_state_ = false;
    static_valid_ = false;
    forward_valid_ = false;
    for (uint32_t v = 0; v < hp.n_views; ++v) frames_pushed_[v] = frame_head_[v] = 0;
    update_positions();
    return Status::Ok();
}

Status Session::push_tokens(const int32_t *ids, size_t n) {
    if (n > 0 && ids == nullptr)
        return make_error(BH07_ERR_INVALID_ARGUMENT, "ids is NULL with n_ids = %zu", n);
    if (n > max_text_)
        return make_error(BH07_ERR_CAPACITY, "%zu instruction tokens exceed the session's %u", n,
                          max_text_);
    const uint32_t vocab = model_.hp().llm.vocab_size;
    for (size_t i = 0; i < n; ++i)
        if (ids[i] < 0 || uint32_t(ids[i]) >= vocab)
            return make_error(BH07_ERR_INVALID_ARGUMENT, "token %zu is %d, outside 0 .. %u", i,
                              ids[i], vocab - 1);
    if (n == n_text_ && (n == 0 || std::memcmp(ids, text_, n * sizeof(int32_t)) == 0))
        return Status::Ok();  // same instruction: its cached K/V stay valid
    if (n) std::memcpy(text_, ids, n * sizeof(int32_t));
    n_text_ = uint32_t(n);
    update_positions();
    static_valid_ = false;
    forward_valid_ = false;
    return Status::Ok();
}

Status Session::push_text(const char *utf8) {
    const Tokenizer *tok = model_.tokenizer();
    if (utf8 == nullptr) return make_error(BH07_ERR_INVALID_ARGUMENT, "utf8 is NULL");
    if (!tok)
        return make_error(BH07_ERR_UNSUPPORTED,
                          "this model has no tokenizer (%s): use "
                          "bh07_context_push_tokens",
                          model_.tokenizer_absent_reason());
    if (max_text_ == 0)
        return make_error(BH07_ERR_UNSUPPORTED, "this model's sequence has no instruction");
    // Bounded scan: a caller's unterminated buffer is read at most one byte past the capacity.
    const size_t n = strnlen(utf8, max_text_bytes_ + 1);
    if (n > max_text_bytes_)
        return make_error(BH07_ERR_CAPACITY,
                          "the instruction exceeds the session's %zu bytes (%d per instruction "
                          "token; raise max_text_tokens)",
                          max_text_bytes_, kTextBytesPerToken);
    const std::string &t = model_.hp().instruction_template;
    const size_t at = template_task_at_, skip = std::strlen(kTaskPlaceholder);
    char *p = text_bytes_;
    std::memcpy(p, t.data(), at);
    std::memcpy(p + at, utf8, n);
    std::memcpy(p + at + n, t.data() + at + skip, t.size() - at - skip);
    const size_t total = t.size() - skip + n;
    size_t count = 0;
    Status st = tok->encode(p, total, tok_, text_new_, max_text_, &count);
    if (st.code == BH07_ERR_CAPACITY && count > max_text_)
        return make_error(BH07_ERR_CAPACITY,
                          "the instruction is %zu tokens in its template, the session holds %u",
                          count, max_text_);
    BH07_TRY(st);
    return push_tokens(text_new_, count);
}

Status Session::push_image(uint32_t view, uint32_t width, uint32_t height, uint32_t stride,
                           const uint8_t *rgb) {
    const HParams &hp = model_.hp();
    if (rgb == nullptr) return make_error(BH07_ERR_INVALID_ARGUMENT, "image pixels are NULL");
    if (view >= hp.n_views)
        return make_error(BH07_ERR_INVALID_ARGUMENT, "view %u, the model has %u", view, hp.n_views);
    if (width == 0 || height == 0 || width > BH07_MAX_IMAGE_SIDE || height > BH07_MAX_IMAGE_SIDE)
        return make_error(BH07_ERR_INVALID_ARGUMENT, "image size %ux%u (1 .. %u a side)", width,
                          height, BH07_MAX_IMAGE_SIDE);
    // Row strides in 64 bits: any uint32_t stride the caller's buffer really has is addressed
    // forwards from rgb, never wrapped into a negative offset.
    const uint64_t row = uint64_t(width) * 3;
    const uint64_t row_stride = stride == 0 ? row : uint64_t(stride);
    if (row_stride < row)
        return make_error(BH07_ERR_INVALID_ARGUMENT, "stride %u < width * 3 = %llu", stride,
                          (unsigned long long)row);
    const size_t frame = size_t(hp.vit.tokens_per_frame()) * hp.llm.und_dim;
    preprocess_image(rgb, width, height, size_t(row_stride), hp.vit, resize_, vision_.image);
    // The tubelet ending at this frame: the view's previous tubelet - 1 frames, oldest first, the
    // oldest pushed one standing in for frames before the first (as the window pads).
    const uint32_t t = hp.vit.tubelet;
    const size_t image = size_t(3) * hp.vit.image_size * hp.vit.image_size;
    float *hist = history_ + size_t(view) * (t - 1) * image;  // [t - 1]: newest first
    const uint32_t have = std::min(frames_pushed_[view], t - 1);
    const float *tubelet[kMaxTubelet];
    for (uint32_t f = 0; f < t; ++f) {
        const uint32_t back = t - 1 - f;  // frames before this one
        tubelet[f] = back == 0   ? vision_.image
                     : have == 0 ? vision_.image
                                 : hist + size_t(std::min(back, have) - 1) * image;
    }
    Exec ex = exec();
    // Encoded aside first: a frame that comes out non-finite must not replace the window's oldest.
    encode_tubelet(model_, vision_, tubelet, frame_new_, ex);
    if (!all_finite(frame_new_, frame))
        return make_error(BH07_ERR_NUMERIC,
                          "the vision encoder produced NaN/Inf for this frame (weights or image "
                          "normalisation out of range); the window is unchanged");
    if (t > 1) {
        std::memmove(hist + image, hist, (t - 2) * image * sizeof(float));
        std::memcpy(hist, vision_.image, image * sizeof(float));
    }
    float *dst = frames_ + (size_t(view) * hp.n_frames + frame_head_[view]) * frame;
    std::memcpy(dst, frame_new_, frame * sizeof(float));
    frame_head_[view] = (frame_head_[view] + 1) % hp.n_frames;
    if (frames_pushed_[view] < hp.n_frames) ++frames_pushed_[view];
    forward_valid_ = false;
    return Status::Ok();
}

Status Session::push_state(const float *state, size_t n) {
    const HParams &hp = model_.hp();
    if (state == nullptr) return make_error(BH07_ERR_INVALID_ARGUMENT, "state is NULL");
    if (n != hp.state_dim)
        return make_error(BH07_ERR_INVALID_ARGUMENT, "state has %zu values, the model takes %u", n,
                          hp.state_dim);
    const size_t i = first_bad_input(state, n);
    if (i < n)
        return make_error(BH07_ERR_INVALID_ARGUMENT,
                          "state[%zu] = %g is not finite or over %g in magnitude", i,
                          double(state[i]), double(BH07_MAX_INPUT_MAGNITUDE));
    std::memcpy(state_, state, n * sizeof(float));
    has_state_ = true;
    forward_valid_ = false;
    return Status::Ok();
}

Status Session::set_embodiment(const char *name) {
    if (name == nullptr || name[0] == 0) {
        emb_ = nullptr;
        return Status::Ok();
    }
    const int i = model_.find_embodiment(name);
    if (i < 0) {
        char known[160] = "";
        size_t at = 0;
        for (const Embodiment &e : model_.embodiments())
            at += size_t(std::snprintf(known + at, at < sizeof(known) ? sizeof(known) - at : 0,
                                       "%s\"%s\"", at ? ", " : "", e.name.c_str()));
        return make_error(BH07_ERR_NOT_FOUND, "the model has no embodiment \"%.64s\" (it has %s)",
                          name, model_.embodiments().empty() ? "none" : known);
    }
    emb_ = &model_.embodiments()[size_t(i)];
    return Status::Ok();
}

Status Session::push_native_state(const float *state, size_t n) {
    if (emb_ == nullptr)
        return make_error(BH07_ERR_STATE, "no embodiment is set (bh07_session_set_embodiment)");
    if (state == nullptr) return make_error(BH07_ERR_INVALID_ARGUMENT, "state is NULL");
    if (n != emb_->state.dim())
        return make_error(BH07_ERR_INVALID_ARGUMENT,
                          "native state has %zu values, embodiment \"%s\" takes %u", n,
                          emb_->name.c_str(), emb_->state.dim());
    const size_t bad = first_non_finite(state, n);
    if (bad < n)
        return make_error(BH07_ERR_INVALID_ARGUMENT, "native state[%zu] = %g is not finite", bad,
                          double(state[bad]));
    const uint32_t S = model_.hp().state_dim;
    emb_->state_to_unified(state, native_state_, S);
    for (uint32_t i = 0; i < n; ++i) {
        const float u = native_state_[emb_->state.slot[i]];
        if (!(std::fabs(u) <= BH07_MAX_INPUT_MAGNITUDE))
            return make_error(BH07_ERR_INVALID_ARGUMENT,
                              "native state[%u] = %g normalises to %g (%s), over %g in magnitude",
                              i, double(state[i]), double(u),
                              norm_mode_name(NormMode(emb_->state.mode[i])),
                              double(BH07_MAX_INPUT_MAGNITUDE));
    }
    return push_state(native_state_, S);
}

Status Session::sample_native_actions(uint32_t num_steps, uint64_t seed, const float *noise,
                                      const float *prefix, uint32_t prefix_len, float *out,
                                      size_t n) {
    if (emb_ == nullptr)
        return make_error(BH07_ERR_STATE, "no embodiment is set (bh07_session_set_embodiment)");
    const HParams &hp = model_.hp();
    const uint32_t T = hp.chunk_len, A = hp.action_dim, N = emb_->action.dim();
    if (out == nullptr) return make_error(BH07_ERR_INVALID_ARGUMENT, "out_actions is NULL");
    if (n != size_t(T) * N)
        return make_error(BH07_ERR_INVALID_ARGUMENT,
                          "n is %zu, expected chunk_len * native action dim = %u * %u", n, T, N);
    BH07_TRY(check_prefix(prefix, prefix_len, T));
    const size_t np = size_t(prefix_len) * N;
    const size_t bad = prefix_len ? first_non_finite(prefix, np) : np;
    if (bad < np)
        return make_error(BH07_ERR_INVALID_ARGUMENT, "native prefix[%zu] is not finite", bad);
    if (prefix_len) emb_->actions_to_unified(prefix, prefix_len, native_prefix_, A);
    BH07_TRY(sample_actions(num_steps, seed, noise, prefix_len ? native_prefix_ : nullptr,
                            prefix_len, native_chunk_, size_t(T) * A));
    // Denormalised into the caller's buffer only once every value is known finite.
    emb_->actions_to_native(native_chunk_, T, A, native_prefix_);
    if (!all_finite(native_prefix_, size_t(T) * N))
        return make_error(BH07_ERR_NUMERIC,
                          "an action overflowed when denormalised (embodiment \"%s\")",
                          emb_->name.c_str());
    std::memcpy(out, native_prefix_, size_t(T) * N * sizeof(float));
    return Status::Ok();
}

// The ring holds the tubelet of each of the view's last n_frames pushes (one per push). Window
// entry `age` is the tubelet ending tubelet * (entries - 1 - age) pushes before the newest; before
// the first push that is the first push's (whose frames are all the first frame).
int Session::window_ring_index(uint32_t view, uint32_t age) const {
    const HParams &hp = model_.hp();
    const uint32_t H = hp.n_frames, pushed = frames_pushed_[view];
    if (pushed == 0) return -1;
    const uint32_t back = std::min(hp.vit.tubelet * (hp.window_tubelets() - 1 - age), pushed - 1);
    return int((frame_head_[view] + H - 1 - back) % H);
}

const float *Session::window_frame(uint32_t view, uint32_t age) const {
    const HParams &hp = model_.hp();
    if (view >= hp.n_views || age >= hp.window_tubelets()) return nullptr;
    int ring = window_ring_index(view, age);
    if (ring < 0) return nullptr;
    const size_t frame = size_t(hp.vit.tokens_per_frame()) * hp.llm.und_dim;
    return frames_ + (size_t(view) * hp.n_frames + size_t(ring)) * frame;
}

Status Session::forward_latents() {
    const HParams &hp = model_.hp();
    for (uint32_t v = 0; v < hp.n_views; ++v)
        if (frames_pushed_[v] == 0)
            return make_error(BH07_ERR_STATE, "view %u has no frame: push one before the forward",
                              v);
    if (!has_state_) return make_error(BH07_ERR_STATE, "no state pushed since create/reset");

    const int Hu = int(hp.llm.und_dim), Ha = int(hp.llm.act_dim);
    const int tpf = int(hp.vit.tokens_per_frame());
    const size_t frame = size_t(tpf) * Hu;
    Exec ex = exec();
    MotPass pass;
    pass.x_und = x_und_;
    pass.und_slots = und_slots_;
    pass.x_act = x_act_;
    pass.act_slots = act_slots_;
    int nu = 0, na = 0, latent_row = -1;
    for (int si = 0; si < n_spans_; ++si) {
        const Span &sp = spans_[si];
        const int b = sp.begin;
        if (static_valid_ && b < static_end_) continue;  // instruction K/V already cached
        switch (sp.kind) {
            case Segment::kText:
            case Segment::kFixed: {
                const int32_t *ids =
                    sp.kind == Segment::kText ? text_ : hp.fixed[size_t(sp.fixed)].data();
                const int n = sp.kind == Segment::kText ? int(n_text_) : sp.len;
                for (int i = 0; i < n; ++i, ++nu) {
                    und_slots_[nu] = b + i;
                    std::memcpy(x_und_ + size_t(nu) * Hu, model_.w().embed + size_t(ids[i]) * Hu,
                                sizeof(float) * Hu);
                }
                break;
            }
            case Segment::kObs:
                for (uint32_t h = 0; h < hp.window_tubelets(); ++h)
                    for (uint32_t v = 0; v < hp.n_views; ++v) {
                        const float *src = window_frame(v, h);
                        const uint32_t place = hp.obs_order == ObsOrder::kViewMajor
                                                   ? v * hp.window_tubelets() + h
                                                   : h * hp.n_views + v;
                        for (int j = 0; j < tpf; ++j) und_slots_[nu + j] = b + int(place) * tpf + j;
                        std::memcpy(x_und_ + size_t(nu) * Hu, src, sizeof(float) * frame);
                        nu += tpf;
                    }
                break;
            case Segment::kLatents:
                latent_row = nu;
                for (uint32_t k = 0; k < hp.n_latents; ++k, ++nu) {
                    und_slots_[nu] = b + int(k);
                    std::memcpy(x_und_ + size_t(nu) * Hu, model_.w().latents + size_t(k) * Hu,
                                sizeof(float) * Hu);
                }
                break;
            case Segment::kState:
                act_slots_[na] = b;
                encode_state(model_, heads_, state_, x_act_ + size_t(na) * Ha, ex);
                ++na;
                break;
            case Segment::kActions:
                break;
        }
    }
    pass.n_und = nu;
    pass.n_act = na;
    MotContext ctx{&mask_, key_present_, positions_, rope_cos_, rope_sin_};
    static_valid_ = false;  // the cache is being rewritten: valid again only if all of it is finite
    forward_valid_ = false;
    mot_forward(model_, mot_, kv_, ctx, pass, ex);
    // Every row's last hidden state; the latents among them are what the caller can read, and the
    // rest feed every denoising step through the cached K/V.
    if (!all_finite(x_und_, size_t(nu) * Hu) || !all_finite(x_act_, size_t(na) * Ha))
        return make_error(BH07_ERR_NUMERIC,
                          "the forward pass produced NaN/Inf (weights or inputs out of range); "
                          "push new inputs and forward again");
    if (latent_row >= 0)
        std::memcpy(latents_, x_und_ + size_t(latent_row) * Hu, sizeof(float) * hp.n_latents * Hu);
    static_valid_ = true;
    forward_valid_ = true;
    return Status::Ok();
}

Status Session::get_latents(float *out, size_t n) const {
    const HParams &hp = model_.hp();
    if (hp.n_latents == 0)
        return make_error(BH07_ERR_INVALID_ARGUMENT, "this model has no latent queries");
    if (out == nullptr) return make_error(BH07_ERR_INVALID_ARGUMENT, "out is NULL");
    const size_t want = size_t(hp.n_latents) * hp.llm.und_dim;
    if (n != want)
        return make_error(BH07_ERR_INVALID_ARGUMENT,
                          "n is %zu, expected n_latents*latent_dim = %zu", n, want);
    if (!forward_valid_)
        return make_error(BH07_ERR_STATE, "no bh07_forward_latents since the context changed");
    std::memcpy(out, latents_, want * sizeof(float));
    return Status::Ok();
}

Status Session::sample_actions(uint32_t num_steps, uint64_t seed, const float *noise,
                               const float *prefix, uint32_t prefix_len, float *out, size_t n) {
    const HParams &hp = model_.hp();
    const size_t T = hp.chunk_len, A = hp.action_dim;
    if (out == nullptr) return make_error(BH07_ERR_INVALID_ARGUMENT, "out_actions is NULL");
    if (n != T * A)
        return make_error(BH07_ERR_INVALID_ARGUMENT,
                          "n is %zu, expected chunk_len*action_dim = %zu", n, T * A);
    if (num_steps > BH07_MAX_STEPS)
        return make_error(BH07_ERR_INVALID_ARGUMENT, "num_steps %u (at most %u)", num_steps,
                          BH07_MAX_STEPS);
    BH07_TRY(check_prefix(prefix, prefix_len, T));
    if (noise && first_bad_input(noise, T * A) < T * A)
        return make_error(BH07_ERR_INVALID_ARGUMENT, "noise[%zu] is not finite or over %g",
                          first_bad_input(noise, T * A), double(BH07_MAX_INPUT_MAGNITUDE));
    const size_t np = size_t(prefix_len) * A;
    if (prefix_len && first_bad_input(prefix, np) < np)
        return make_error(BH07_ERR_INVALID_ARGUMENT, "prefix[%zu] is not finite or over %g",
                          first_bad_input(prefix, np), double(BH07_MAX_INPUT_MAGNITUDE));
    if (!forward_valid_)
        return make_error(BH07_ERR_STATE, "no bh07_forward_latents since the context changed");

    const uint32_t N = num_steps ? num_steps : hp.default_steps;
    const size_t dprefix = size_t(prefix_len) * A;
    const int a0 = action_begin_;
    for (size_t r = 0; r < T; ++r) act_slots_[r] = a0 + int(r);
    MotPass pass;
    pass.n_act = int(T);
    pass.act_slots = act_slots_;
    pass.x_act = x_act_;
    MotContext ctx{&mask_, key_present_, positions_, rope_cos_, rope_sin_};
    const float dt = 1.0f / float(N);
    Exec ex = exec();
    // Pass 0 is plain flow sampling. An MPG model then samples again, refinement_iters times,
    // from fresh noise (elements r*T*A.. of the seed's stream for pass r), each step's action
    // features refined against the previous pass's clean actions (model/mpg.h); the directions
    // of pass r's step i are the M*Hu elements after all passes' noise, in (r, i) order.
    const MpgParams &mpg = hp.mpg;
    const uint32_t passes = 1 + (mpg.active() ? mpg.refinement_iters : 0);
    const uint64_t dir_base = uint64_t(passes) * T * A,
                   dirs_per_step = uint64_t(mpg.projections) * hp.llm.und_dim;
    for (uint32_t pass_i = 0; pass_i < passes; ++pass_i) {
        if (pass_i == 0 && noise)
            std::memcpy(x_t_, noise, T * A * sizeof(float));
        else
            normal_noise(seed, x_t_, T * A, uint64_t(pass_i) * T * A);
        for (uint32_t i = 0; i < N; ++i) {
            const int32_t b = hp.time_bucket(i, N, prefix_len > 0);
            const int32_t full = hp.time_bucket(N, N, prefix_len > 0);  // prefix rows: t = 1
            for (size_t r = 0; r < T; ++r) bucket_[r] = r < prefix_len ? full : b;
            if (dprefix) std::memcpy(x_t_, prefix, dprefix * sizeof(float));
            encode_actions(model_, heads_, x_t_, bucket_, int(T), x_act_, ex);
            if (pass_i > 0)
                mpg_refine(model_, mpg_, x_act_, seed,
                           dir_base + (uint64_t(pass_i - 1) * N + i) * dirs_per_step, ex);
            mot_forward(model_, mot_, kv_, ctx, pass, ex);
            decode_actions(model_, heads_, x_act_, int(T), velocity_, ex);
            if (!all_finite(velocity_, T * A))
                return make_error(BH07_ERR_NUMERIC,
                                  "denoising step %u (pass %u) produced a NaN/Inf velocity", i,
                                  pass_i);
            for (size_t j = 0; j < T * A; ++j) x_t_[j] += dt * velocity_[j];
            if (dprefix) std::memcpy(x_t_, prefix, dprefix * sizeof(float));
        }
        if (!all_finite(x_t_, T * A))  // finite velocities can still overflow the sum
            return make_error(BH07_ERR_NUMERIC, "sampling produced NaN/Inf actions");
        if (pass_i + 1 < passes) mpg_prepare(model_, mpg_, heads_, x_t_, ex);
    }
    std::memcpy(out, x_t_, T * A * sizeof(float));
    return Status::Ok();
}

}  // namespace bh07
