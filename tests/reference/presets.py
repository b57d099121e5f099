"""Checkpoint configurations in the official Being-H config.json layout (tiny / wide)."""


# Official-layout presets: the official config.json has no sequence_template, no latent queries,
# a conversation template and a prompt template; the tokenizer is Qwen3's cut to vocab_base ids
# plus the Being-H special tokens (hf_tokenizer.derive_small), the embedding a little larger
# than the tokenizer (as Qwen's 151936 rows hold 151669 tokens).
OFFICIAL = {"tiny_official": ("tiny", 512, 528), "wide_official": ("wide", 4000, 4096),
            "tiny_official_mpg": ("tiny", 512, 528), "wide_official_mpg": ("wide", 4000, 4096)}
# The official LIBERO recipe's MPG settings (lambda > 0 runs the refinement pass).
MPG = dict(use_mpg=True, mpg_lambda=0.5, mpg_num_projections=32, mpg_refinement_iters=1,
           mpg_gate_temperature=2.0)


# The paper's vision encoder: V-JEPA 2.1 in place of InternViT (patch 16 over tubelets of two
# frames, 3-D RoPE interpolated from its 256 px grid, modality embedding, final LayerNorm), with
# Meta's own constructor arguments for the features; four frames make two tubelets per view.
VJEPA = ("tiny_vjepa", "wide_vjepa")


def vjepa_vit(vit):
    return dict(model_type="vjepa2_1", image_size=64 if vit["image_size"] == 56 else vit["image_size"],
                patch_size=16, hidden_size=vit["hidden_size"],
                num_hidden_layers=vit["num_hidden_layers"],
                num_attention_heads=vit["num_attention_heads"],
                intermediate_size=vit["intermediate_size"], layer_norm_eps=1e-6, tubelet_size=2,
                use_rope=True, interpolate_rope=True, modality_embedding=True, use_silu=False,
                qkv_bias=True, n_registers=0, has_cls_first=False, is_causal=False)


def config_for(preset):
    if preset in VJEPA:
        cfg = config_for(preset[:-len("_vjepa")])
        cfg["vit_config"] = vjepa_vit(cfg["vit_config"])
        cfg.update(num_frames=4, force_image_size=cfg["vit_config"]["image_size"],
                   name_or_path=f"reference-{preset}")
        return cfg
    if preset in ("tiny_mpg", "wide_mpg"):  # the paper's layout with MPG (benchmarks)
        cfg = config_for(preset[:-4])
        cfg.update(MPG, name_or_path=f"reference-{preset}")
        return cfg
    if preset in OFFICIAL:
        base, _, vocab = OFFICIAL[preset]
        cfg = config_for(base)
        del cfg["sequence_template"]
        cfg["num_latent_queries"] = 0
        cfg["llm_config"]["vocab_size"] = vocab
        # Trained with training-time RTC: a prefix takes the official RTC path (bf16 buckets).
        cfg.update(template="being_h0", prompt_template="long", max_text_tokens=96,
                   use_training_time_rtc=True, use_inference_prefix_overwrite=True,
                   name_or_path=f"reference-{preset}")
        if preset.endswith("_mpg"):
            cfg.update(MPG)
        return cfg
    if preset == "tiny":
        vit = dict(image_size=56, patch_size=14, hidden_size=32, num_hidden_layers=2,
                   num_attention_heads=2, intermediate_size=64, layer_norm_eps=1e-6)
        llm = dict(hidden_size=64, intermediate_size=128, num_hidden_layers=2,
                   num_attention_heads=4, num_key_value_heads=2, head_dim=16,
                   rms_norm_eps=1e-6, rope_theta=1e6, vocab_size=256,
                   expert_config=dict(hidden_size=32, intermediate_size=64))
        extra = dict(action_chunk_length=8, num_latent_queries=4, num_views=2, num_frames=2,
                     max_text_tokens=16)
    elif preset == "wide":
        vit = dict(image_size=224, patch_size=14, hidden_size=1024, num_hidden_layers=2,
                   num_attention_heads=16, intermediate_size=4096, layer_norm_eps=1e-6)
        llm = dict(hidden_size=2048, intermediate_size=6144, num_hidden_layers=2,
                   num_attention_heads=16, num_key_value_heads=8, head_dim=128,
                   rms_norm_eps=1e-6, rope_theta=1e6, vocab_size=4096,
                   expert_config=dict(hidden_size=1024, intermediate_size=3072))
        extra = dict(action_chunk_length=20, num_latent_queries=16, num_views=2, num_frames=4,
                     max_text_tokens=64)
    else:
        raise ValueError(f"unknown preset {preset!r} (tiny, wide)")
    # What InternViT-300M's own config.json states (the official config class defaults to the
    # 6B model's qkv_bias=False, qk_normalization=True, rms_norm): explicit, as in real checkpoints.
    vit.update(qkv_bias=True, qk_normalization=False, norm_type="layer_norm", hidden_act="gelu")
    cfg = dict(model_type="beingh", architectures=["BeingH"], name_or_path=f"reference-{preset}",
               llm_config=llm, vit_config=vit, downsample_ratio=0.5,
               num_inference_timesteps=4, max_action_dim=200, max_state_dim=200,
               sequence_template=["text", "obs", "state", "latents", "actions"],
               action_bidirectional=False, connector_layer_norm_eps=1e-5,
               use_flow_matching=True, use_expert=True, force_image_size=vit["image_size"])
    cfg.update(extra)
    return cfg
