#!/usr/bin/python3
"""Computes reference outputs of a checkpoint for a fixed, seeded scenario.

  python3 tests/reference/golden.py --checkpoint DIR --out GOLDEN_DIR [--seed N] [--threads 2]

The scenario (also replayed by the C++ parity test from the manifest):
  instruction tokens; view v gets frames[v] pushed in order (odd sizes, to exercise crop+resize);
  one state; noise. Outputs, as raw little-endian float32 files listed in manifest.json:
  frame_tokens (the window's connector tokens, [n_frames / tubelet, n_views, tokens, Hu]),
  vit_hidden (ViT output of the tubelet the last push completed, CLS dropped), latents [K, Hu], velocity [T, A] (one
  evaluation at x = noise, bucket 0), actions [T, A] (default steps, no prefix), actions_prefix
  [T, A] (3 steps, prefix of 3 rows).
"""
import argparse
import json
import os
import sys

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from model import BeingH07  # noqa: E402
from safetensors_io import load_file  # noqa: E402


def load_checkpoint(d):
    with open(os.path.join(d, "config.json")) as f:
        cfg = json.load(f)
    model = BeingH07(cfg)
    sd = {}
    for n in sorted(os.listdir(d)):
        if n.endswith(".safetensors"):
            sd.update(load_file(os.path.join(d, n)))
    # A checkpoint bh07-train exported holds what the runtime uses: lm_head and V-JEPA's
    # hierarchical norms_block.0-2 (which no forward here reads) may be absent.
    res = model.load_state_dict({k: v.float() for k, v in sd.items()}, strict=False)
    unused = ("language_model.lm_head.", "vit_model.norms_block.0.", "vit_model.norms_block.1.",
              "vit_model.norms_block.2.")
    missing = [k for k in res.missing_keys if not k.startswith(unused)]
    assert not missing and not res.unexpected_keys, (missing, res.unexpected_keys)
    return cfg, model.eval()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--checkpoint", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    cfg, model = load_checkpoint(args.checkpoint)
    rng = np.random.default_rng(args.seed)
    V, H = cfg["num_views"], cfg["num_frames"]
    T, A, S = cfg["action_chunk_length"], cfg["max_action_dim"], cfg["max_state_dim"]
    vocab = cfg["llm_config"]["vocab_size"]

    text = [int(t) for t in rng.integers(0, vocab, size=min(7, cfg.get("max_text_tokens", 64)))]
    task = None
    if "sequence_template" not in cfg:  # an official checkpoint: the official prompt
        from official_prompt import official_template
        task = "pick up the red block, then place it in the bowl"
        segments, text = official_template(cfg, os.path.join(args.checkpoint, "tokenizer.json"),
                                           task)
        model.use_template(segments, obs_view_major=True)
    sizes = [(61, 47), (40, 72), (97, 97), (130, 90), (56, 56)]
    # view 0 gets H+1 frames (the ring wraps), the others one (the oldest fills the window)
    pushes = [(0, i) for i in range(H + 1)] + [(v, 0) for v in range(1, V)]
    images = []
    for k, (v, _) in enumerate(pushes):
        w, h = sizes[k % len(sizes)]
        if cfg["vit_config"]["image_size"] > 100:
            w, h = w * 3, h * 3
        images.append((v, rng.integers(0, 256, size=(h, w, 3), dtype=np.uint8)))
    state = torch.from_numpy(rng.uniform(-1, 1, size=S).astype(np.float32))
    noise = torch.from_numpy(rng.standard_normal(size=(T, A)).astype(np.float32))
    prefix = torch.from_numpy(rng.uniform(-1, 1, size=(3, A)).astype(np.float32))

    with torch.no_grad():
        # A view's window: its last H frames, the oldest repeated in front while fewer were
        # pushed, cut into consecutive tubelets (oldest first), each encoded as a clip of its own.
        t = model.tubelet
        per_view = [[] for _ in range(V)]
        for v, img in images:
            per_view[v].append(model.preprocess(img))

        def padded(frames, n):
            return [frames[0]] * max(0, n - len(frames)) + frames[-n:]

        last_view = images[-1][0]
        _, vit_hidden = model.encode_tubelet(padded(per_view[last_view], t))  # the last push's
        window = [[None] * V for _ in range(H // t)]  # [H / t][V] oldest first
        for v in range(V):
            frames = padded(per_view[v], H)
            for j in range(H // t):
                window[j][v] = model.encode_tubelet(frames[j * t:(j + 1) * t])[0]
        zeros = torch.zeros(T, dtype=torch.long)
        latents, velocity = model.run(text, window, state, noise, zeros)
        steps = cfg.get("num_inference_timesteps", 4)
        actions = model.sample(text, window, state, noise, steps)
        actions_prefix = model.sample(text, window, state, noise, 3, prefix)
        actions_prefix_plain = actions_prefix  # what the cached sampler (no MPG) must match
        if cfg.get("use_mpg") and cfg.get("mpg_lambda", 0) and cfg.get("mpg_refinement_iters", 1):
            # The runtime's MPG passes with seed 0 (bh07_parity's): pass r > 0 draws its noise
            # and its steps' directions from the seed's counter-based stream (src/model/mpg.h).
            from rng import normal_noise
            R, M = cfg.get("mpg_refinement_iters", 1), cfg.get("mpg_num_projections", 32)
            hu = cfg["llm_config"]["hidden_size"]

            def mpg_sample(n_steps, pre):
                noises = [noise] + [torch.from_numpy(normal_noise(0, T * A, r * T * A)).view(T, A)
                                    for r in range(1, R + 1)]
                base = (R + 1) * T * A
                dirs = []
                for r in range(1, R + 1):
                    per_step = []
                    for i in range(n_steps):
                        first = base + ((r - 1) * n_steps + i) * M * hu
                        dd = torch.from_numpy(normal_noise(0, M * hu, first)).view(M, hu)
                        per_step.append(dd / torch.norm(dd, dim=1, keepdim=True))
                    dirs.append(per_step)
                return model.sample_mpg(text, window, state, noises, n_steps, dirs, pre)

            # "velocity" stays what bh07_parity compares: one step's result minus the noise.
            velocity = mpg_sample(1, None) - noise
            plain = actions
            actions = mpg_sample(steps, None)
            actions_prefix = mpg_sample(3, prefix)
            change = float((actions - plain).abs().max())
            print(f"MPG moves the actions by max {change:.4g} (max |action| "
                  f"{float(plain.abs().max()):.4g})")
            assert change > 1e-3, "MPG changes nothing: the parity check would be vacuous"
        # The reference's own prefix-cached sampler must agree with the full-sequence one.
        cached_latents, cache = model.prefix_cache(text, window, state)
        cached = model.sample_cached(cache, noise, 3, prefix)
        drift = max(float((cached - actions_prefix_plain).abs().max()),
                    float((cached_latents - latents).abs().max()) if latents.numel() else 0.0)
        assert drift < 1e-4, f"prefix-cached reference drifts by {drift}"

    os.makedirs(args.out, exist_ok=True)
    manifest = {"text": text, "images": [], "arrays": {}, "steps": steps}
    if task is not None:  # the runtime is given the task as text (push_text)
        manifest["task"] = task
    for k, (v, img) in enumerate(images):
        name = f"image{k}.u8"
        img.tofile(os.path.join(args.out, name))
        manifest["images"].append({"view": v, "width": img.shape[1], "height": img.shape[0], "file": name})

    def put(name, t):
        a = t.detach().float().numpy().astype(np.float32)
        a.tofile(os.path.join(args.out, name + ".f32"))
        manifest["arrays"][name] = list(a.shape)

    put("state", state)
    put("noise", noise)
    put("prefix", prefix)
    put("frame_tokens", torch.stack([torch.stack(r) for r in window]))
    put("vit_hidden", vit_hidden)
    put("latents", latents)
    put("velocity", velocity)
    put("actions", actions)
    put("actions_prefix", actions_prefix)
    with open(os.path.join(args.out, "manifest.json"), "w") as f:
        json.dump(manifest, f, indent=1)
    print(f"golden written to {args.out}")


if __name__ == "__main__":
    main()
