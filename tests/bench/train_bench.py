#!/usr/bin/python3
"""Training step time and peak memory: bh07-train against PyTorch autograd eager, on the same
model, batch and thread count, in one run.

  python3 tests/bench/train_bench.py --build build [--layers 2] [--steps 3] [--threads 2]

The reference writes a `wide` checkpoint with --layers per stack (bf16, so the f32 conversion is
exact) and bh07-convert makes the f32 model bh07-train starts from. Both sides train a batch of
two synthetic samples (the model's 2 views x 4 frames, one future frame each) with the same
loss terms; PyTorch uses the reference model, resampler and frozen future encoder of
tests/reference/ (train_ref.py) with torch.optim.AdamW. Reported: the median step time after one
warm-up step, each process's peak RSS, and their ratios. Never asserted."""
import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import time

import numpy as np
import torch

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "reference"))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--build", default="build")
    ap.add_argument("--layers", type=int, default=2)
    ap.add_argument("--steps", type=int, default=3)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    work = os.path.join(args.build, "train_bench_work")
    os.makedirs(work, exist_ok=True)
    ckpt = os.path.join(work, f"wide{args.layers}")
    if not os.path.exists(os.path.join(ckpt, "config.json")):
        subprocess.run([sys.executable, os.path.join(HERE, "..", "reference", "make_checkpoint.py"),
                        "--preset", "wide", "--layers", str(args.layers), "--seed", "5", "--out", ckpt],
                       check=True, capture_output=True)
    model_path = os.path.join(work, f"wide{args.layers}_f32.gguf")
    if not os.path.exists(model_path):
        subprocess.run([os.path.join(args.build, "bh07-convert"), ckpt, model_path, "--quiet"],
                       check=True)

    # bh07-train: steps + 1 (the first is the warm-up), per-step seconds from its log
    log = os.path.join(work, "steps.jsonl")
    if os.path.exists(log):
        os.remove(log)
    r = subprocess.run(["/usr/bin/time", "-v", os.path.join(args.build, "bh07-train"),
                        "--model", model_path, "--data", "synthetic", "--steps", str(args.steps + 1),
                        "--batch", "2", "--threads", str(args.threads), "--log", log],
                       capture_output=True, text=True)
    if r.returncode:
        sys.exit(r.stderr)
    rss_bh07 = [int(l.split()[-1]) for l in r.stderr.splitlines() if "Maximum resident" in l][0] * 1024
    plan = [l for l in r.stderr.splitlines() if "memory" in l and "planned" in l]
    secs = [json.loads(l)["seconds"] for l in open(log)]
    bh07_step = statistics.median(np.diff(secs))

    # PyTorch autograd eager, in a child process so its peak RSS is its own
    code = f"""
import resource, sys, time, statistics, torch, numpy as np
sys.path.insert(0, {os.path.join(HERE, "..", "reference")!r})
from golden import load_checkpoint
from posterior import Resampler
from train_ref import future_encoder, ref_train
torch.set_num_threads({args.threads})
cfg, model = load_checkpoint({ckpt!r})
for p in model.parameters(): p.requires_grad_(True)
c = cfg["llm_config"]; K = cfg["num_latent_queries"]; Hu = c["hidden_size"]
res = Resampler(K, Hu, c["num_attention_heads"], 4 * Hu, 2)
fut = future_encoder(model)
rng = np.random.default_rng(0)
S = cfg["vit_config"]["image_size"]; T = cfg["action_chunk_length"]; A = cfg["max_action_dim"]
batch = [dict(text=[1, 2, 3, 4], images=[torch.tensor(rng.standard_normal((3, S, S)), dtype=torch.float32)
                                        for _ in range(cfg["num_views"] * cfg["num_frames"])],
              future_images=[torch.tensor(rng.standard_normal((3, S, S)), dtype=torch.float32)],
              state=torch.zeros(cfg["max_state_dim"]), a=torch.zeros(T, A), eps=torch.randn(T, A),
              t=0.5, mask=torch.ones(T, A)) for _ in range(2)]
w = dict(align=1e-3, norm=1e-4, rank=1e-4, tau=Hu ** 0.5, align_layers=1,
         P=torch.linalg.qr(torch.randn(Hu, 16))[0])
times = []
for i in range({args.steps + 1}):
    t0 = time.perf_counter()
    ref_train(model, res, fut, batch, w, 1, 1e-4, 1e-5, 1.0)
    times.append(time.perf_counter() - t0)
print(statistics.median(times[1:]), resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    if out.returncode:
        sys.exit(out.stderr)
    torch_step, rss_torch = out.stdout.split()[-2:]
    torch_step, rss_torch = float(torch_step), int(rss_torch)
    print(f"wide, {args.layers} layers per stack, batch 2 (8 context + 1 future frame each), "
          f"{args.threads} threads; median of {args.steps} steps after one warm-up")
    print(f"{'':18s}{'step s':>10s}{'peak RSS MiB':>15s}")
    print(f"{'PyTorch eager':18s}{torch_step:10.2f}{rss_torch / 2**20:15.0f}")
    print(f"{'bh07-train':18s}{bh07_step:10.2f}{rss_bh07 / 2**20:15.0f}")
    if plan:
        print(plan[0].replace("bh07-train: ", "bh07-train's plan: "))
    print(f"ratios: step {torch_step / bh07_step:.2f}x faster than PyTorch; "
          f"peak RSS {rss_bh07 / rss_torch:.2f}x PyTorch's")


if __name__ == "__main__":
    main()
