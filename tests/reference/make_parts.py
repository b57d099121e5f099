#!/usr/bin/python3
"""Writes small public-part look-alikes for bh07-convert assemble, in their publishers' layouts.

  python3 tests/reference/make_parts.py --out DIR [--seed N]

DIR/vjepa.pt           Meta's V-JEPA 2.1 checkpoint layout (torch.save of a dict): the reference's
                       V-JEPA encoder (tiny: width 32, 2 heads, 2 blocks, patch 16) under
                       ema_encoder with DDP's "module.backbone." prefix, with both tokenizers and
                       both modality embeddings and the four norms_block as Meta's ViT holds them,
                       beside a predictor, an optimiser state, an epoch and a strided tensor (all
                       of which the reader must read past).
DIR/vjepa_pos_embed.pt the same with a learned position table (V-JEPA 2's sincos pos_embed): a
                       feature bh07's V-JEPA path does not run.
DIR/vjepa_swiglu.pt    the same with a SwiGLU MLP (Meta's use_silu: fc1, fc2, fc3).
DIR/qwen3_und/         a Qwen3 causal LM in Hugging Face's layout (config.json, model.safetensors):
                       width 64, 2 layers, 4 heads / 2 kv heads of 16, vocab 256.
DIR/qwen3_act/         a smaller one of the same layer and head layout (width 32): the action
                       expert.
DIR/qwen3_bad_heads/   one with 8 heads: it cannot share the joint attention.
"""
import argparse
import collections
import json
import os
import sys

import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from model import VJepaVit  # noqa: E402
from safetensors_io import save_file  # noqa: E402

VIT = dict(model_type="vjepa2_1", image_size=64, patch_size=16, hidden_size=32,
           num_hidden_layers=2, num_attention_heads=2, intermediate_size=64, layer_norm_eps=1e-6,
           tubelet_size=2, interpolate_rope=True, modality_embedding=True)


def vjepa_checkpoint(g, extra=None):
    enc = VJepaVit(VIT)
    sd = collections.OrderedDict()
    with torch.no_grad():
        for k, p in enc.state_dict().items():
            scale = 1.0 if k.endswith("weight") and "norm" in k else 0.0
            sd["module.backbone." + k] = (scale + 0.2 * torch.randn(p.shape, generator=g)
                                          if p.dim() <= 1 or "mod_embed" in k else
                                          torch.randn(p.shape, generator=g) / p[0].numel() ** 0.5)
    d, p = VIT["hidden_size"], VIT["patch_size"]
    sd["module.backbone.patch_embed_img.proj.weight"] = torch.randn(d, 3, 1, p, p, generator=g)
    sd["module.backbone.patch_embed_img.proj.bias"] = torch.randn(d, generator=g)
    sd["module.backbone.img_mod_embed"] = torch.randn(1, 1, d, generator=g)
    for extra_key, value in (extra or {}).items():
        sd["module.backbone." + extra_key] = value
    predictor = collections.OrderedDict(
        [("module.backbone.mask_tokens.0", torch.randn(1, 1, 16, generator=g)),
         ("module.backbone.predictor_embed.weight", torch.randn(16, d, generator=g)[:, ::1]),
         ("module.backbone.strided", torch.randn(4, 6, generator=g)[:, 1:4])])
    return {"ema_encoder": sd, "predictor": predictor, "epoch": 7, "loss": 0.25,
            "opt": {"state": {0: {"step": torch.tensor(3.0), "exp_avg": torch.zeros(3)}},
                    "param_groups": [{"lr": 1e-4, "betas": (0.9, 0.999), "params": [0]}]},
            "batch_size": 24, "world_size": 8}


def qwen3(out, g, hidden, mlp, heads=4, kv=2, head_dim=16, layers=2, vocab=256):
    os.makedirs(out, exist_ok=True)
    cfg = dict(model_type="qwen3", architectures=["Qwen3ForCausalLM"], hidden_size=hidden,
               intermediate_size=mlp, num_hidden_layers=layers, num_attention_heads=heads,
               num_key_value_heads=kv, head_dim=head_dim, rms_norm_eps=1e-6, rope_theta=1e6,
               vocab_size=vocab, hidden_act="silu", attention_bias=False, rope_scaling=None,
               tie_word_embeddings=False, torch_dtype="bfloat16")
    with open(os.path.join(out, "config.json"), "w") as f:
        json.dump(cfg, f, indent=1)

    def w(*shape):
        return (torch.randn(*shape, generator=g) / shape[-1] ** 0.5).to(torch.bfloat16)

    def norm(n):
        return (1.0 + 0.1 * torch.randn(n, generator=g)).to(torch.bfloat16)

    t = {"model.embed_tokens.weight": (0.5 * torch.randn(vocab, hidden, generator=g)).to(torch.bfloat16),
         "model.norm.weight": norm(hidden), "lm_head.weight": w(vocab, hidden)}
    for i in range(layers):
        b = f"model.layers.{i}."
        t.update({b + "input_layernorm.weight": norm(hidden),
                  b + "post_attention_layernorm.weight": norm(hidden),
                  b + "self_attn.q_proj.weight": w(heads * head_dim, hidden),
                  b + "self_attn.k_proj.weight": w(kv * head_dim, hidden),
                  b + "self_attn.v_proj.weight": w(kv * head_dim, hidden),
                  b + "self_attn.o_proj.weight": w(hidden, heads * head_dim),
                  b + "self_attn.q_norm.weight": norm(head_dim),
                  b + "self_attn.k_norm.weight": norm(head_dim),
                  b + "mlp.gate_proj.weight": w(mlp, hidden),
                  b + "mlp.up_proj.weight": w(mlp, hidden),
                  b + "mlp.down_proj.weight": w(hidden, mlp)})
    save_file(t, os.path.join(out, "model.safetensors"), {"format": "pt"})


def main():
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", required=True)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    g = torch.Generator().manual_seed(args.seed)
    torch.save(vjepa_checkpoint(g), os.path.join(args.out, "vjepa.pt"))
    d = VIT["hidden_size"]
    torch.save(vjepa_checkpoint(g, {"pos_embed": torch.zeros(1, 16, d)}),
               os.path.join(args.out, "vjepa_pos_embed.pt"))
    torch.save(vjepa_checkpoint(g, {"blocks.0.mlp.fc3.weight": torch.zeros(d, 64)}),
               os.path.join(args.out, "vjepa_swiglu.pt"))
    qwen3(os.path.join(args.out, "qwen3_und"), g, 64, 128)
    qwen3(os.path.join(args.out, "qwen3_act"), g, 32, 64)
    qwen3(os.path.join(args.out, "qwen3_bad_heads"), g, 32, 64, heads=8, kv=2, head_dim=4)
    print(f"wrote parts to {args.out}")


if __name__ == "__main__":
    main()
