// Session: one robot's inference state over a shared Model.
//
// Slot layout. The sequence is planned once, at creation, as a fixed array of slots: the
// template's segments in order, each at its maximum length (text: max_text_tokens; obs:
// n_frames * n_views * tokens_per_frame, frame-major or view-major as the model says; state: 1;
// latents: K; actions: T; a fixed run: its tokens).
// Text slots beyond the current instruction are absent: they get no position id and are never
// attended. Position ids are consecutive over present slots. The KV cache, the block mask and
// all buffers are indexed by slot, so nothing is re-planned when the instruction changes.
//
// Caching. With the causal mask, segments before the first per-step segment (obs or state) — the
// instruction in the paper's layout, the system turn and "<img>" in the official one — depend on
// nothing that changes per step; their K/V are kept until the instruction changes. forward_latents
// computes the rest of the prefix; every denoising step then runs only the T action rows against
// the cached K/V.
#pragma once

#include <cstdint>
#include <memory>

#include "base/status.h"
#include "core/arena.h"
#include "core/block_mask.h"
#include "core/thread_pool.h"
#include "model/heads.h"
#include "model/image_preprocess.h"
#include "model/model.h"
#include "model/mot.h"
#include "model/mpg.h"
#include "model/vision.h"
#include "session/work_estimate.h"
#include "text/tokenizer.h"

namespace bh07 {

// What a session will cost, known before it is made (bh07_session_plan).
struct SessionPlan {
    uint64_t arena_bytes = 0;
    int n_threads = 0;
    uint32_t max_text_tokens = 0;
    uint32_t n_slots = 0;
    bool attention_bf16 = false;  // masked attention on bf16 operands (bh07_session_params)
    WorkEstimate work;
};

class Session {
  public:
    // Computes the plan without allocating anything.
    // attention: a bh07_attention (bh07_session_params.attention).
    static Status estimate(const Model &model, int n_threads, uint32_t max_text_tokens,
                           SessionPlan *out, uint32_t attention = BH07_ATTENTION_AUTO);
    // memory == nullptr: the session allocates its arena. Otherwise the arena is the caller's
    // memory_bytes at memory (aligned to Arena::kAlign; CAPACITY if smaller than the plan).
    static Status create(const Model &model, int n_threads, uint32_t max_text_tokens,
                         std::unique_ptr<Session> *out, void *memory = nullptr,
                         size_t memory_bytes = 0, uint32_t attention = BH07_ATTENTION_AUTO);

    Status reset();
    Status push_tokens(const int32_t *ids, size_t n);
    // The model's instruction template around utf8 (NUL-terminated), tokenised in session memory.
    Status push_text(const char *utf8);
    // Bytes of caller text push_text takes (16 per instruction token the session holds).
    size_t max_text_bytes() const { return max_text_bytes_; }
    Status push_image(uint32_t view, uint32_t width, uint32_t height, uint32_t stride,
                      const uint8_t *rgb);
    Status push_state(const float *state, size_t n);
    // The embodiment the native calls use (name == nullptr or "": none). NOT_FOUND names the
    // model's embodiments.
    Status set_embodiment(const char *name);
    const Embodiment *embodiment() const { return emb_; }
    // The embodiment's native state, normalised into the unified slots (others zero).
    Status push_native_state(const float *state, size_t n);
    // sample_actions, then the mapped slots denormalised: out is chunk_len x native action dim.
    // A prefix is native too (prefix_len x native action dim), normalised into the unified slots
    // (others zero) before it is inpainted.
    Status sample_native_actions(uint32_t num_steps, uint64_t seed, const float *noise,
                                 const float *prefix, uint32_t prefix_len, float *out, size_t n);
    Status forward_latents();
    Status get_latents(float *out, size_t n) const;
    Status sample_actions(uint32_t num_steps, uint64_t seed, const float *noise,
                          const float *prefix, uint32_t prefix_len, float *out, size_t n);

    const Model &model() const { return model_; }
    size_t arena_bytes() const { return arena_.capacity(); }
    // Where the arena goes (bh07_memory_info): the K/V cache, the frame window, and the calls'
    // scratch, overlaid by lifetime, beside what it would take unshared.
    struct MemoryBreakdown {
        size_t kv_cache = 0, window = 0, scratch = 0, scratch_unshared = 0;
    };
    const MemoryBreakdown &memory_breakdown() const { return breakdown_; }
    int n_threads() const { return n_threads_; }
    uint32_t max_text_tokens() const { return max_text_; }
    bool attention_bf16() const { return attention_bf16_; }

    // For tests: the connector tokens of the tubelet at window position `age` (0 = oldest, up to
    // window_tubelets() - 1) of a view, [tokens_per_frame, und_dim]; nullptr if the view has no
    // frame.
    const float *window_frame(uint32_t view, uint32_t age) const;
    // For tests: the ViT output of the last encoded tubelet, [patches, vit dim] (CLS dropped;
    // after the final norm where the model has one).
    const float *last_vit_hidden() const { return vision_last_hidden(vision_, model_.hp()); }

  private:
    explicit Session(const Model &m) : model_(m) {}
    // Sizes only, no memory.
    Status layout(int n_threads, uint32_t max_text_tokens, uint32_t attention);
    void plan(Arena &arena);
    void update_positions();
    int window_ring_index(uint32_t view, uint32_t age) const;
    Exec exec() { return Exec{*pool_, act_q_, act_q_bytes_}; }

    const Model &model_;
    std::unique_ptr<ThreadPool> pool_;
    Arena arena_;
    MemoryBreakdown breakdown_;
    BlockMask mask_;

    // layout (slots)
    int n_threads_ = 1;
    uint32_t max_text_ = 0;
    int n_slots_ = 0;
    struct Span {  // one template segment's slots
        Segment kind;
        int begin, len;
        int fixed;  // index into hp.fixed for kFixed
    };
    Span spans_[kMaxSegments];
    int n_spans_ = 0;
    int text_begin_ = 0, text_len_ = 0, action_begin_ = 0;
    int static_end_ = 0;  // slots before this are the reusable instruction prefix
    int max_und_rows_ = 0, max_act_rows_ = 0;
    bool attention_bf16_ = false;  // the K/V cache in bf16 and attention on bf16 operands

    // arena-backed buffers
    VisionScratch vision_;
    ResizeScratch resize_;
    MotScratch mot_;
    HeadsScratch heads_;
    MpgScratch mpg_;
    KvCache kv_;
    float *frames_ = nullptr;     // [views, n_frames (ring: the tubelet of each push), tpf, Hu]
    float *frame_new_ = nullptr;  // [tokens_per_frame, Hu]: a tubelet checked before it enters
    float *history_ = nullptr;    // [views, tubelet - 1, 3, S, S]: each view's previous frames
    float *x_und_ = nullptr, *x_act_ = nullptr;
    int32_t *und_slots_ = nullptr, *act_slots_ = nullptr;
    int32_t *positions_ = nullptr;
    uint8_t *key_present_ = nullptr;
    float *rope_cos_ = nullptr, *rope_sin_ = nullptr;
    int32_t *text_ = nullptr;
    int32_t *text_new_ = nullptr;  // push_text's ids before they replace the instruction
    char *text_bytes_ = nullptr;   // push_text's instruction inside its template
    size_t max_text_bytes_ = 0;
    size_t template_task_at_ = 0;  // where the instruction template's placeholder starts
    TokenizerScratch tok_;
    float *state_ = nullptr;
    float *native_state_ = nullptr;   // push_native_state's unified vector [state_dim]
    float *native_chunk_ = nullptr;   // sample_native_actions' unified chunk [T * action_dim]
    float *native_prefix_ = nullptr;  // ... and its unified prefix [T * action_dim]
    const Embodiment *emb_ = nullptr;
    float *latents_ = nullptr;
    float *x_t_ = nullptr, *velocity_ = nullptr;
    int32_t *bucket_ = nullptr;
    uint32_t *frames_pushed_ = nullptr;  // per view, saturates at n_frames
    uint32_t *frame_head_ = nullptr;     // per view, next ring index to write
    uint8_t *act_q_ = nullptr;           // activations quantised for q8_0/q4_0 products
    size_t act_q_bytes_ = 0;

    // context state
    uint32_t n_text_ = 0;
    bool has_state_ = false;
    bool static_valid_ = false;   // instruction K/V in the cache match the instruction
    bool forward_valid_ = false;  // prefix K/V and latents match the whole context
};

}  // namespace bh07
