// Hyper-parameters of a Being-H0.7 model, as stored in the GGUF metadata (keys "beingh07.*").
// read() validates every value and every cross-constraint, so later code may trust them.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "base/status.h"

namespace bh07 {

namespace gguf {
class File;
class Writer;
}  // namespace gguf

extern const char *const kArchitecture;  // "beingh07"

// The sequence is a template of segments. Dynamic ones appear at most once: the instruction
// ("text"), the camera window ("obs"), the robot state, the latent queries and the action chunk.
// Fixed token runs ("fixed": role markers, system prompt, <img>, BOS/EOS, newlines) may appear
// anywhere, any number of times, their ids stored in the model.
enum class Segment : uint8_t { kText, kObs, kState, kLatents, kActions, kFixed };
const char *segment_name(Segment s);

// Order of the window's frames within the obs segment.
enum class ObsOrder : uint8_t {
    kFrameMajor,  // "frame_major": oldest frame's views first (the paper's layout)
    kViewMajor,   // "view_major": each camera's frames together (the official Being-H0.5 policy)
};

// How a camera frame becomes the model's square input (model/image_preprocess.h).
enum class ImageResize : uint8_t {
    kCropBilinear,        // "crop_bilinear": centre square crop, then bilinear to S
    kShorterBicubicCrop,  // "shorter_bicubic_crop": the official policy's PIL bicubic + crop
};
const char *image_resize_name(ImageResize r);
Status parse_image_resize(const std::string &name, ImageResize *out);

// Which vision encoder family a model's ViT is: it names the tensors (model/weights.cpp) and says
// which of the features below exist (HParams::validate ties them together).
enum class VitLayout : uint8_t {
    kInternVit,  // "internvit": Being-H0.5's InternViT-300M (CLS, learned positions, layer scale)
    kVjepa21,    // "vjepa2.1": the paper's V-JEPA 2.1 (no CLS, 3-D RoPE, modality embedding,
                 // final LayerNorm, a 3-D patch conv over tubelets of `tubelet` frames)
};
const char *vit_layout_name(VitLayout l);

struct VitParams {
    VitLayout layout = VitLayout::kInternVit;
    uint32_t image_size = 0;  // input side in pixels
    uint32_t patch_size = 0;
    uint32_t dim = 0;
    uint32_t n_layers = 0;
    uint32_t n_heads = 0;
    uint32_t mlp_dim = 0;
    float ln_eps = 1e-6f;
    bool use_cls = true;
    bool layer_scale = true;
    uint32_t shuffle = 2;  // pixel-shuffle factor per side (downsample ratio 0.5 -> 2)
    // "learned" (InternViT: a table added to the tokens) or "rope3d" (V-JEPA: rotary positions
    // in time, height and width applied to q and k in every block; model/vision.h).
    std::string position_embedding = "learned";
    uint32_t tubelet = 1;  // frames per patch: 1 an image tokenizer, 2 V-JEPA's video tubelets
    bool modality_embedding = false;  // V-JEPA 2.1: one learned vector added to every patch token
    bool final_norm = false;          // a LayerNorm after the last block (V-JEPA's norms_block[-1])
    // rope3d: the patch grid the rotary positions were trained at. Positions along height and
    // width are scaled by (rope_grid - 1) / (grid - 1), as V-JEPA 2.1's interpolate_rope does
    // (its pretrained grid is 256 px / 16 = 16); 0: positions are the patch indices.
    uint32_t rope_grid = 0;
    float rope_theta = 1e4f;
    ImageResize resize = ImageResize::kCropBilinear;
    std::vector<float> mean = {0.485f, 0.456f, 0.406f};
    std::vector<float> std = {0.229f, 0.224f, 0.225f};

    uint32_t grid() const { return image_size / patch_size; }  // patches per side
    uint32_t n_patches() const { return grid() * grid(); }
    uint32_t n_tokens() const { return n_patches() + (use_cls ? 1 : 0); }
    uint32_t tokens_per_frame() const { return n_patches() / (shuffle * shuffle); }
    uint32_t shuffled_dim() const { return dim * shuffle * shuffle; }
    // rope3d: the rotated width of each axis (time, height, width) within a head, V-JEPA's
    // 2 * ((head_dim / 3) / 2); the head's remaining dimensions are not rotated.
    uint32_t rope_axis_dims() const { return 2 * ((dim / n_heads / 3) / 2); }
    uint32_t patch_inputs() const { return 3 * tubelet * patch_size * patch_size; }
};

struct LlmParams {
    uint32_t n_layers = 0;
    uint32_t n_heads = 0;
    uint32_t n_kv_heads = 0;
    uint32_t head_dim = 0;
    uint32_t vocab_size = 0;
    float rms_eps = 1e-6f;
    float rope_theta = 1e6f;
    uint32_t und_dim = 0, und_mlp = 0;  // understanding expert (Qwen3-1.7B: 2048, 6144)
    uint32_t act_dim = 0, act_mlp = 0;  // action expert (1024, 3072)
    float connector_ln_eps = 1e-5f;
};

// MPG (the official policy's "manifold-preserving gating" refinement, model/mpg.h): present when
// the checkpoint was trained with use_mpg; it runs when lambda > 0 and refinement_iters > 0.
struct MpgParams {
    bool present = false;
    float lambda = 0.0f;            // mpg_lambda: residual strength
    uint32_t projections = 32;      // mpg_num_projections: sliced-Wasserstein directions
    uint32_t refinement_iters = 1;  // mpg_refinement_iters: extra sampling passes
    float temperature = 2.0f;       // mpg_gate_temperature
    float ln_eps = 1e-5f;           // the parameter-free LayerNorms' epsilon (PyTorch's default)
    bool active() const { return present && lambda != 0.0f && refinement_iters > 0; }
};

// How a denoising step's time becomes the action encoder's bucket on the prefix (RTC) path.
enum class PrefixBucket : uint8_t {
    kExact,  // "exact": floor(buckets * i / N), as the official policy's plain path
    kBf16,   // "bf16": the official RTC path of checkpoints trained with training-time RTC, which
             // computes (t * buckets).long() on a bf16 tensor (t = i/N rounded to bf16, the
             // product rounded to bf16, then truncated): e.g. step 1 of 3 gets 334, not 333
};

struct HParams {
    std::string name;
    VitParams vit;
    LlmParams llm;
    uint32_t action_dim = 200, state_dim = 200;
    uint32_t chunk_len = 0;        // T
    uint32_t default_steps = 4;    // Euler steps when a call asks for 0
    uint32_t time_buckets = 1000;  // num_timestep_buckets: the bucket of t = 1
    PrefixBucket prefix_bucket = PrefixBucket::kExact;
    // Training-time RTC: the largest prefix (delay) the model was trained to be inpainted with
    // (the official simulated_delay; bh07-train's rtc_max_delay); 0: not trained with it.
    uint32_t rtc_max_delay = 0;
    std::vector<std::string> camera_names;  // one per view, or empty (names are for the caller)
    uint32_t n_latents = 0;                 // K
    uint32_t n_views = 1, n_frames = 1;
    // Entries of one view's window: each encodes vit.tubelet consecutive frames (model/vision.h).
    uint32_t window_tubelets() const { return n_frames / vit.tubelet; }
    bool action_bidirectional = false;
    uint32_t max_text_tokens = 64;  // default instruction capacity of a session
    MpgParams mpg;
    std::vector<Segment> sequence;            // segment order; actions last
    std::vector<std::vector<int32_t>> fixed;  // token ids of each kFixed segment, in order
    ObsOrder obs_order = ObsOrder::kFrameMajor;
    // What bh07_context_push_text tokenises: this text with "{task_description}" (exactly once)
    // replaced by the caller's instruction (the official policy's instruction_template, with {k}
    // already the chunk length).
    std::string instruction_template = "{task_description}";

    Status read(const gguf::File &f);
    void write(gguf::Writer &w) const;
    // Checks every value against its meaning and this build's maxima (BH07_MAX_* in bh07.h).
    Status validate() const;
    Status validate_vit() const;  // the vision layout's features (part of validate)
    // The action encoder's bucket for denoising step i of n (rows outside a prefix);
    // on_prefix_path: the call has a prefix (the official RTC path).
    int32_t time_bucket(uint32_t i, uint32_t n, bool on_prefix_path) const;
    // Slots of the planned sequence with `text_tokens` instruction slots (64-bit: never wraps).
    uint64_t sequence_slots(uint32_t text_tokens) const;
};

// Names -> segments; fixed runs are the entries "fixed".
Status parse_sequence_template(const std::vector<std::string> &names, std::vector<Segment> *out);

extern const char *const kTaskPlaceholder;        // "{task_description}"
constexpr size_t kMaxSegments = 32;               // template entries
constexpr uint32_t kMaxTubelet = 4;               // frames per vision tubelet
constexpr size_t kMaxFixedTokens = 4096;          // all fixed runs together
constexpr size_t kMaxInstructionTemplate = 4096;  // bytes
constexpr uint32_t kMaxMpgProjections = 1024;
constexpr uint32_t kMaxMpgIters = 8;

}  // namespace bh07
