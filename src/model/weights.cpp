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

// The ViT in its layout's official names: InternViT as Being-H0.5's checkpoints hold it, V-JEPA 2.1
// as Meta's VisionTransformer names its modules, under "vit_model." (the runtime uses the last of
// its four norms_block LayerNorms, the one its forward applies after the last block).
void vision_tensors(Walker &wk, const VitParams &vp, ModelWeights *w) {
    const uint64_t D = vp.dim, p = vp.patch_size, t = vp.tubelet;
    const bool vjepa = vp.layout == VitLayout::kVjepa21;
    if (vjepa) {
        const std::string patch =
            t > 1 ? "vit_model.patch_embed.proj" : "vit_model.patch_embed_img.proj";
        wk.matrix(patch + ".weight", {D, 3, t, p, p}, w->patch.w);
        wk.t(patch + ".bias", {D}, InitKind::kBias, &w->patch.b);
        if (vp.modality_embedding)
            wk.t(t > 1 ? "vit_model.video_mod_embed" : "vit_model.img_mod_embed", {1, 1, D},
                 InitKind::kEmbedding, &w->modality);
    } else {
        const std::string emb = "vit_model.embeddings.";
        if (vp.use_cls) wk.t(emb + "class_embedding", {1, 1, D}, InitKind::kEmbedding, &w->cls);
        wk.matrix(emb + "patch_embedding.weight", {D, 3, p, p}, w->patch.w);
        wk.t(emb + "patch_embedding.bias", {D}, InitKind::kBias, &w->patch.b);
        wk.t(emb + "position_embedding", {1, uint64_t(vp.n_tokens()), D}, InitKind::kEmbedding,
             &w->pos);
    }
    w->vit.resize(vp.n_layers);
    const int d = int(D), f = int(vp.mlp_dim);
    for (uint32_t i = 0; i < vp.n_layers; ++i) {
        VitLayer &l = w->vit[i];
        const std::string b =
            (vjepa ? "vit_model.blocks." : "vit_model.encoder.layers.") + std::to_string(i) + ".";
        wk.linear(b + "attn.qkv", l.qkv, 3 * d, d, true);
        wk.linear(b + "attn.proj", l.proj, d, d, true);
        wk.linear(b + "mlp.fc1", l.fc1, f, d, true);
        wk.linear(b + "mlp.fc2", l.fc2, d, f, true);
        wk.norm(b + "norm1.weight", d, &l.norm1_w);
        wk.t(b + "norm1.bias", {D}, InitKind::kBias, &l.norm1_b);
        wk.norm(b + "norm2.weight", d, &l.norm2_w);
        wk.t(b + "norm2.bias", {D}, InitKind::kBias, &l.norm2_b);
        if (vp.layer_scale) {
            wk.t(b + "ls1", {D}, InitKind::kLayerScale, &l.ls1);
            wk.t(b + "ls2", {D}, InitKind::kLayerScale, &l.ls2);
        }
    }
    if (vp.final_norm) {
        wk.norm("vit_model.norms_block.3.weight", d, &w->final_norm_w);
        wk.t("vit_model.norms_block.3.bias", {D}, InitKind::kBias, &w->final_norm_b);
    }
}

}  // namespace

void visit_tensors(const HParams &hp, ModelWeights *w, TensorVisitor &v) {
    Walker wk{v};
    const VitParams &vp = hp.vit;
    const LlmParams &lp = hp.llm;
    vision_tensors(wk, vp, w);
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
    // lm_head: the runtime never decodes text; posterior.*: bh07-train's training-only branch;
    // V-JEPA's first three norms_block LayerNorms normalise the hierarchical outputs its
    // pretraining distils, not the last layer's.
    for (const char *prefix : {"language_model.lm_head", "posterior.", "vit_model.norms_block.0.",
                               "vit_model.norms_block.1.", "vit_model.norms_block.2."})
        if (name.rfind(prefix, 0) == 0) return true;
    return false;
}

}  // namespace bh07
