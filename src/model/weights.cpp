#include "model/weights.h"

namespace bh07 {

namespace {

// The H0.7-only tensors are not published yet: their names live here alone.
const char *const kLatentQueries = "latent_queries";

using Shape = std::vector<uint64_t>;

struct Walker {
    TensorVisitor &v;
    void t(const std::string &name, Shape shape, InitKind kind, const float **slot) {
        v.tensor(name, shape, kind, slot, nullptr);
    }
    void matrix(const std::string &name, Shape shape, WeightMatrix &m) {
        m.rows = int(shape[0]);
        m.cols = 1;
        for (size_t d = 1; d < shape.size(); ++d) m.cols *= int(shape[d]);
        v.tensor(name, shape, InitKind::kWeight, nullptr, &m);
    }
    void linear(const std::string &prefix, Linear &l, int out, int in, bool bias) {
        matrix(prefix + ".weight", {uint64_t(out), uint64_t(in)}, l.w);
        if (bias) t(prefix + ".bias", {uint64_t(out)}, InitKind::kBias, &l.b);
    }
    void norm(const std::string &name, int dim, const float **slot) {
        t(name, {uint64_t(dim)}, InitKind::kNorm, slot);
    }
};

void expert(Walker &wk, const std::string &base, const std::string &sfx, ExpertLayer &e, int dim,
            int mlp, const LlmParams &p) {
    int qd = int(p.n_heads * p.head_dim), kvd = int(p.n_kv_heads * p.head_dim);
    std::string at = base + ".self_attn.", ml = base + ".mlp" + sfx + ".";
    wk.linear(at + "q_proj" + sfx, e.q, qd, dim, false);
    wk.linear(at + "k_proj" + sfx, e.k, kvd, dim, false);
    wk.linear(at + "v_proj" + sfx, e.v, kvd, dim, false);
    wk.linear(at + "o_proj" + sfx, e.o, dim, qd, false);
    wk.norm(at + "q_norm" + sfx + ".weight", int(p.head_dim), &e.q_norm);
    wk.norm(at + "k_norm" + sfx + ".weight", int(p.head_dim), &e.k_norm);
    wk.linear(ml + "gate_proj", e.gate, mlp, dim, false);
    wk.linear(ml + "up_proj", e.up, mlp, dim, false);
    wk.linear(ml + "down_proj", e.down, dim, mlp, false);
    wk.norm(base + ".input_layernorm" + sfx + ".weight", dim, &e.in_norm);
    wk.norm(base + ".post_attention_layernorm" + sfx + ".weight", dim, &e.post_norm);
}

}  // namespace

void visit_tensors(const HParams &hp, ModelWeights *w, TensorVisitor &v) {
    Walker wk{v};
    const VitParams &vp = hp.vit;
    const LlmParams &lp = hp.llm;
    const int D = int(vp.dim), p = int(vp.patch_size);
    const std::string emb = "vit_model.embeddings.";
    if (vp.use_cls)
        wk.t(emb + "class_embedding", {1, 1, uint64_t(D)}, InitKind::kEmbedding, &w->cls);
    wk.matrix(emb + "patch_embedding.weight", {uint64_t(D), 3, uint64_t(p), uint64_t(p)},
              w->patch.w);
    wk.t(emb + "patch_embedding.bias", {uint64_t(D)}, InitKind::kBias, &w->patch.b);
    wk.t(emb + "position_embedding", {1, uint64_t(vp.n_tokens()), uint64_t(D)},
         InitKind::kEmbedding, &w->pos);
    w->vit.resize(vp.n_layers);
    for (uint32_t i = 0; i < vp.n_layers; ++i) {
        VitLayer &l = w->vit[i];
        std::string b = "vit_model.encoder.layers." + std::to_string(i) + ".";
        wk.linear(b + "attn.qkv", l.qkv, 3 * D, D, true);
        wk.linear(b + "attn.proj", l.proj, D, D, true);
        wk.linear(b + "mlp.fc1", l.fc1, int(vp.mlp_dim), D, true);
        wk.linear(b + "mlp.fc2", l.fc2, D, int(vp.mlp_dim), true);
        wk.norm(b + "norm1.weight", D, &l.norm1_w);
        wk.t(b + "norm1.bias", {uint64_t(D)}, InitKind::kBias, &l.norm1_b);
        wk.norm(b + "norm2.weight", D, &l.norm2_w);
        wk.t(b + "norm2.bias", {uint64_t(D)}, InitKind::kBias, &l.norm2_b);
        if (vp.layer_scale) {
            wk.t(b + "ls1", {uint64_t(D)}, InitKind::kLayerScale, &l.ls1);
            wk.t(b + "ls2", {uint64_t(D)}, InitKind::kLayerScale, &l.ls2);
        }
    }
    const int S = int(vp.shuffled_dim()), Hu = int(lp.und_dim), Ha = int(lp.act_dim);
    wk.norm("connector.mlp1.0.weight", S, &w->conn_ln_w);
    wk.t("connector.mlp1.0.bias", {uint64_t(S)}, InitKind::kBias, &w->conn_ln_b);
    wk.linear("connector.mlp1.1", w->conn1, Hu, S, true);
    wk.linear("connector.mlp1.3", w->conn2, Hu, Hu, true);

    wk.t("language_model.model.embed_tokens.weight", {lp.vocab_size, uint64_t(Hu)},
         InitKind::kEmbedding, &w->embed);
    if (hp.n_latents > 0)
        wk.t(kLatentQueries, {hp.n_latents, uint64_t(Hu)}, InitKind::kEmbedding, &w->latents);
    w->layers.resize(lp.n_layers);
    for (uint32_t i = 0; i < lp.n_layers; ++i) {
        std::string b = "language_model.model.layers." + std::to_string(i);
        expert(wk, b, "", w->layers[i].und, Hu, int(lp.und_mlp), lp);
        expert(wk, b, "_mot_gen", w->layers[i].act, Ha, int(lp.act_mlp), lp);
    }
    wk.norm("language_model.model.norm.weight", Hu, &w->norm_und);
    wk.norm("language_model.model.norm_mot_gen.weight", Ha, &w->norm_act);

    wk.linear("proprio_encoder_robot.layer1", w->state1, Ha, int(hp.state_dim), true);
    wk.linear("proprio_encoder_robot.layer2", w->state2, Ha, Ha, true);
    wk.linear("action_encoder.W1", w->act1, Ha, int(hp.action_dim), true);
    wk.linear("action_encoder.W2", w->act2, Ha, 2 * Ha, true);
    wk.linear("action_encoder.W3", w->act3, Ha, Ha, true);
    wk.linear("action_decoder.layer1", w->dec1, Ha, Ha, true);
    wk.linear("action_decoder.layer2", w->dec2, int(hp.action_dim), Ha, true);
    if (hp.mpg.present) {
        wk.linear("action_to_vlm_proj", w->act_to_und, Hu, Ha, true);
        wk.linear("vlm_to_action_proj", w->und_to_act, Ha, Hu, true);
        wk.linear("mpg.obs_proj", w->mpg_obs, Hu, Hu, true);
        wk.linear("mpg.action_proj", w->mpg_act, Hu, Ha, true);
        wk.linear("mpg.enhancement_proj", w->mpg_enh, Hu, Hu, true);
    }
}

bool is_unused_tensor(const std::string &name) {
    // lm_head: the runtime never decodes text; posterior.*: bh07-train's training-only branch.
    return name.rfind("language_model.lm_head", 0) == 0 || name.rfind("posterior.", 0) == 0;
}

}  // namespace bh07
