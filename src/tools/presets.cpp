#include "tools/presets.h"

#include <cmath>

#include "core/rng.h"

namespace bh07 {

namespace {
// The paper's vision encoder in place of InternViT: V-JEPA 2.1 with patch 16 over tubelets of two
// frames, 3-D RoPE interpolated from its 16 x 16 pretraining grid, a modality embedding and the
// final LayerNorm (model/vision.h). The window keeps its frames: H / 2 tubelets per view.
void use_vjepa(HParams &hp) {
    VitParams &v = hp.vit;
    v.layout = VitLayout::kVjepa21;
    v.patch_size = 16;
    v.image_size = v.image_size == 56 ? 64 : v.image_size;  // tiny: 4 x 4 patches as before
    v.use_cls = v.layer_scale = false;
    v.position_embedding = "rope3d";
    v.tubelet = 2;
    v.modality_embedding = v.final_norm = true;
    v.rope_grid = 16;
    hp.n_frames = hp.n_frames < 4 ? 4 : hp.n_frames;
}
}  // namespace

bool preset_hparams(const std::string &name, HParams *out) {
    const std::string tail = "_vjepa";
    if (name.size() > tail.size() &&
        name.compare(name.size() - tail.size(), tail.size(), tail) == 0) {
        const std::string base = name.substr(0, name.size() - tail.size());
        if (base != "tiny" && base != "wide" && base != "full") return false;
        HParams hp;
        if (!preset_hparams(base, &hp)) return false;
        use_vjepa(hp);
        hp.name = "bh07-random-" + name;
        *out = hp;
        return true;
    }
    HParams hp;
    hp.name = "bh07-random-" + name;
    hp.action_dim = hp.state_dim = 200;
    hp.default_steps = 4;
    hp.vit.patch_size = 14;
    hp.llm.rope_theta = 1e6f;
    if (name == "tiny" || name == "toy") {
        hp.vit.image_size = 56;  // 4x4 patches -> 2x2 = 4 tokens per frame
        hp.vit.dim = 32;
        hp.vit.n_layers = 2;
        hp.vit.n_heads = 2;
        hp.vit.mlp_dim = 64;
        hp.llm.n_layers = 2;
        hp.llm.n_heads = 4;
        hp.llm.n_kv_heads = 2;
        hp.llm.head_dim = 16;
        hp.llm.vocab_size = 256;
        hp.llm.und_dim = 64;
        hp.llm.und_mlp = 128;
        hp.llm.act_dim = 32;
        hp.llm.act_mlp = 64;
        hp.chunk_len = 8;
        hp.n_latents = 4;
        hp.n_views = 2;
        hp.n_frames = 2;
        hp.max_text_tokens = 16;
        if (name == "toy") {  // examples/toy_task's policy: tiny with one camera and 8x8 patches
            hp.vit.patch_size = 7;  // of 7 px -> 4x4 = 16 tokens per frame (a 4-token frame
            hp.n_views = 1;         // hides the small moving balls from a tiny ViT)
        }
    } else if (name == "micro") {  // the smallest whole model: seeds for the fuzzers
        hp.action_dim = hp.state_dim = 8;
        hp.vit.image_size = 28;  // 2x2 patches -> 1 token per frame
        hp.vit.dim = 8;
        hp.vit.n_layers = 1;
        hp.vit.n_heads = 2;
        hp.vit.mlp_dim = 16;
        hp.llm.n_layers = 1;
        hp.llm.n_heads = 2;
        hp.llm.n_kv_heads = 1;
        hp.llm.head_dim = 8;
        hp.llm.vocab_size = 16;
        hp.llm.und_dim = 16;
        hp.llm.und_mlp = 16;
        hp.llm.act_dim = 8;
        hp.llm.act_mlp = 16;
        hp.chunk_len = 2;
        hp.n_latents = 2;
        hp.n_views = 1;
        hp.n_frames = 2;
        hp.max_text_tokens = 4;
    } else if (name == "wide" || name == "full") {
        const bool full = name == "full";
        hp.vit.image_size = 224;
        hp.vit.dim = 1024;
        hp.vit.n_layers = full ? 24 : 2;
        hp.vit.n_heads = 16;
        hp.vit.mlp_dim = 4096;
        hp.llm.n_layers = full ? 28 : 2;
        hp.llm.n_heads = 16;
        hp.llm.n_kv_heads = 8;
        hp.llm.head_dim = 128;
        hp.llm.vocab_size = full ? 151936 : 4096;
        hp.llm.und_dim = 2048;
        hp.llm.und_mlp = 6144;
        hp.llm.act_dim = 1024;
        hp.llm.act_mlp = 3072;
        hp.chunk_len = 20;
        hp.n_latents = 16;
        hp.n_views = 2;
        hp.n_frames = 4;
        hp.max_text_tokens = full ? 128 : 64;
    } else {
        return false;
    }
    hp.sequence = {Segment::kText, Segment::kObs, Segment::kState, Segment::kLatents,
                   Segment::kActions};
    *out = hp;
    return true;
}

void init_tensor(InitScheme scheme, InitKind kind, const std::vector<uint64_t> &shape,
                 uint64_t seed, uint64_t index, float *out) {
    uint64_t n = 1, fan_in = 1;
    for (size_t d = 0; d < shape.size(); ++d) {
        n *= shape[d];
        if (d > 0) fan_in *= shape[d];
    }
    const bool test = scheme == InitScheme::kTest;
    double stdv = 0.0, mean = 0.0;  // of a uniform distribution
    switch (kind) {
        case InitKind::kWeight:
            stdv = 1.0 / std::sqrt(double(fan_in)) / (test ? 1.0 : std::sqrt(3.0));
            break;
        case InitKind::kBias:
            stdv = test ? 0.02 : 0.0;
            break;
        case InitKind::kEmbedding:
            stdv = test ? 0.5 : 0.02;
            break;
        case InitKind::kNorm:
            mean = 1.0, stdv = test ? 0.1 / std::sqrt(3.0) : 0.0;
            break;
        case InitKind::kLayerScale:
            mean = test ? 0.3 : 1.0, stdv = test ? 0.1 / std::sqrt(3.0) : 0.0;
            break;
    }
    const double half_width = stdv * std::sqrt(3.0);
    uint64_t state = mix64(seed ^ mix64(index + 0x632BE59BD9B4E019ull));
    for (uint64_t i = 0; i < n; ++i) {
        state += 0x9E3779B97F4A7C15ull;
        double u = double(mix64(state) >> 11) * 0x1.0p-53;  // [0, 1)
        out[i] = float(mean + (2.0 * u - 1.0) * half_width);
    }
}

void random_tensor(InitKind kind, const std::vector<uint64_t> &shape, uint64_t seed, uint64_t index,
                   float *out) {
    init_tensor(InitScheme::kTest, kind, shape, seed, index, out);
}

}  // namespace bh07
