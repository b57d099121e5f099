#!/usr/bin/python3
"""End-to-end latency of bh07 (f32, bf16, q8_0, q4_0) against the PyTorch reference in eager mode, on the
same weights, same inputs and the same thread count, in one run.

  python3 tests/bench/e2e_bench.py --build build [--layers 4] [--reps 5] [--threads 2]

The reference writes a `wide` checkpoint with --layers per stack (bf16, so the f32 conversion is
exact); bh07-convert makes f32, bf16, q8_0 and q4_0 models of it (bf16 has its own kernel only on
AVX-512 BF16 CPUs; elsewhere it is widened to f32 at load). Phases (median of --reps, after one
warm-up): ViT per frame (preprocess + encoder + connector), prefix (context + latent queries), one
denoising step, whole chunk (prefix + default steps). PyTorch baselines:
  (a) as the official Being-H0.5 code runs: the whole sequence through all layers at every step;
  (b) the same algorithm as bh07: prefix K/V computed once, then only the action rows per step.
MPG: the same checkpoint with the official MPG modules (lambda 0.5, one refinement pass, 32
projections), f32, against PyTorch (a) running the official MPG inference; its cost is the chunk
time against the plain f32 chunk. Ends with one line of ratios.
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import time

import numpy as np
import torch

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "reference"))
from golden import load_checkpoint  # noqa: E402

TYPES = ("f32", "bf16", "q8_0", "q4_0")


def timed(fn, reps):
    fn()  # warm-up
    out = []
    for _ in range(reps):
        t = time.perf_counter()
        fn()
        out.append((time.perf_counter() - t) * 1e3)
    return statistics.median(out)


def torch_blas():
    cfg = torch.__config__.show()
    for line in cfg.splitlines():
        if "BLAS_INFO" in line:
            blas = line.split("BLAS_INFO=")[1].split(",")[0]
            break
    else:
        blas = "?"
    try:
        libs = subprocess.run(["ldd", torch._C.__file__], capture_output=True, text=True).stdout
        so = sorted({l.split("=>")[1].split()[0] for l in libs.splitlines()
                     if "blas" in l.lower() and "=>" in l})
    except Exception:  # noqa: BLE001
        so = []
    real = []
    for s in so:
        try:
            real.append(os.path.realpath(s))
        except OSError:
            real.append(s)
    return blas, real


def run(cmd, **kw):
    res = subprocess.run(cmd, capture_output=True, text=True, **kw)
    if res.returncode:
        sys.exit(f"{' '.join(cmd)} failed:\n{res.stdout}\n{res.stderr}")
    return res.stdout


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--build", default="build")
    ap.add_argument("--layers", type=int, default=4)
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    # Versioned: files from before the GGUF naming / config-key changes are not reused.
    work = os.path.join(args.build, "bench_work_v3")
    os.makedirs(work, exist_ok=True)
    ckpt = os.path.join(work, f"wide{args.layers}")
    py = sys.executable
    if not os.path.exists(os.path.join(ckpt, "config.json")):
        run([py, os.path.join(HERE, "..", "reference", "make_checkpoint.py"), "--preset", "wide",
             "--layers", str(args.layers), "--seed", "5", "--out", ckpt])
    ckpt_mpg = ckpt + "_mpg"
    if not os.path.exists(os.path.join(ckpt_mpg, "config.json")):
        run([py, os.path.join(HERE, "..", "reference", "make_checkpoint.py"), "--preset",
             "wide_mpg", "--layers", str(args.layers), "--seed", "5", "--out", ckpt_mpg])
    convert = os.path.join(args.build, "bh07-convert")
    bench = os.path.join(args.build, "tests", "bench", "bh07_e2e_bench")
    bh = {}
    sizes = {}
    for t in TYPES:
        path = os.path.join(work, f"wide{args.layers}_{t}.gguf")
        if not os.path.exists(path):
            run([convert, ckpt, path, "--type", t, "--quiet"])
        sizes[t] = os.path.getsize(path)
        bh[t] = json.loads(run([bench, path, "--threads", str(args.threads), "--reps", str(args.reps)]))
    mpg_path = os.path.join(work, f"wide{args.layers}_mpg_f32.gguf")
    if not os.path.exists(mpg_path):
        run([convert, ckpt_mpg, mpg_path, "--quiet"])
    bh["mpg"] = json.loads(run([bench, mpg_path, "--threads", str(args.threads), "--reps",
                                str(args.reps)]))

    torch.set_num_threads(args.threads)
    blas, libs = torch_blas()
    cfg, model = load_checkpoint(ckpt)
    rng = np.random.default_rng(0)
    V, H, T, A = cfg["num_views"], cfg["num_frames"], cfg["action_chunk_length"], cfg["max_action_dim"]
    text = [int(t) for t in rng.integers(0, cfg["llm_config"]["vocab_size"], size=8)]
    img = rng.integers(0, 256, size=(240, 320, 3), dtype=np.uint8)
    state = torch.zeros(cfg["max_state_dim"]) + 0.1
    noise = torch.from_numpy(rng.standard_normal((T, A)).astype(np.float32))
    steps = cfg.get("num_inference_timesteps", 4)
    pt = {}
    with torch.no_grad():
        pt["vit_frame_ms"] = timed(lambda: model.encode_frame(model.preprocess(img)), args.reps)
        frame, _ = model.encode_frame(model.preprocess(img))
        window = [[frame] * V for _ in range(H)]
        zeros = torch.zeros(T, dtype=torch.long)
        pt["a_step_ms"] = timed(lambda: model.run(text, window, state, noise, zeros), args.reps)
        pt["a_chunk_ms"] = timed(lambda: model.sample(text, window, state, noise, steps), args.reps)
        pt["b_prefix_ms"] = timed(lambda: model.prefix_cache(text, window, state), args.reps)
        _, cache = model.prefix_cache(text, window, state)
        pt["b_step_ms"] = timed(lambda: model.velocity_cached(cache, noise, zeros), args.reps)
        pt["b_chunk_ms"] = timed(
            lambda: model.sample_cached(model.prefix_cache(text, window, state)[1], noise, steps),
            args.reps)
        drift = float((model.sample_cached(cache, noise, steps) -
                       model.sample(text, window, state, noise, steps)).abs().max())
        cfg_m, model_m = load_checkpoint(ckpt_mpg)
        R, M = cfg_m["mpg_refinement_iters"], cfg_m["mpg_num_projections"]
        hu = cfg_m["llm_config"]["hidden_size"]
        noises = [noise] * (R + 1)
        dirs = [[torch.nn.functional.normalize(torch.randn(M, hu), dim=1)] * steps] * R
        pt["a_chunk_mpg_ms"] = timed(
            lambda: model_m.sample_mpg(text, window, state, noises, steps, dirs), args.reps)

    print(f"wide, {args.layers} layers per stack, {V} views x {H} frames, T={T}, {steps} steps; "
          f"{args.threads} threads; median of {args.reps}")
    print(f"PyTorch {torch.__version__}: BLAS_INFO={blas}, BLAS libraries {libs}, "
          f"torch threads {torch.get_num_threads()}; baseline (b) vs (a) max |diff| {drift:.2e}")
    hdr = f"{'':22s}{'ViT/frame':>11s}{'prefix':>11s}{'1 step':>11s}{'chunk':>11s}  ms"
    print(hdr)
    print(f"{'PyTorch (a) full seq':22s}{pt['vit_frame_ms']:11.1f}{'-':>11s}{pt['a_step_ms']:11.1f}{pt['a_chunk_ms']:11.1f}")
    print(f"{'PyTorch (b) cached':22s}{pt['vit_frame_ms']:11.1f}{pt['b_prefix_ms']:11.1f}{pt['b_step_ms']:11.1f}{pt['b_chunk_ms']:11.1f}")
    for t in TYPES:
        r = bh[t]
        print(f"{'bh07 ' + t:22s}{r['vit_frame_ms']:11.1f}{r['prefix_ms']:11.1f}{r['step_ms']:11.1f}{r['chunk_ms']:11.1f}"
              f"   file {sizes[t] / 2**20:7.1f} MiB, weights {r['weights_bytes'] / 2**20:7.1f} MiB, "
              f"arena {r['arena_bytes'] / 2**20:5.1f} MiB, peak RSS {r['peak_rss_bytes'] / 2**20:7.1f} MiB "
              f"({r['peak_rss_bytes'] / (r['weights_bytes'] + r['arena_bytes']):.3f} x (weights + arena))")
    for t in TYPES:
        r = bh[t]
        print(f"{'  finite checks ' + t:22s} image {r['check_image_us']:.1f} us "
              f"({100e-3 * r['check_image_us'] / r['vit_frame_ms']:.3f}% of ViT/frame), forward "
              f"{r['check_forward_us']:.1f} us ({100e-3 * r['check_forward_us'] / r['prefix_ms']:.3f}% of prefix), "
              f"step {r['check_step_us']:.2f} us ({100e-3 * 2 * r['check_step_us'] / r['step_ms']:.4f}% of 1 step)")
    m = bh["mpg"]
    print(f"{'PyTorch (a) + MPG':22s}{pt['vit_frame_ms']:11.1f}{'-':>11s}{'-':>11s}{pt['a_chunk_mpg_ms']:11.1f}")
    print(f"{'bh07 f32 + MPG':22s}{m['vit_frame_ms']:11.1f}{m['prefix_ms']:11.1f}{m['step_ms']:11.1f}{m['chunk_ms']:11.1f}"
          f"   (one refinement pass: chunk {m['chunk_ms'] / bh['f32']['chunk_ms']:.2f}x the plain f32 chunk; "
          f"arena {m['arena_bytes'] / 2**20:5.1f} MiB)")
    f, q8 = bh["f32"], bh["q8_0"]
    print("ratios: chunk f32 vs (a) %.2fx, f32 vs (b) %.2fx, q8_0 vs (b) %.2fx; q8_0/f32 prefix %.2fx, "
          "step %.2fx; ViT f32 vs PyTorch %.2fx; q4_0 file / f32 file %.3f; MPG chunk f32 vs (a)+MPG "
          "%.2fx, MPG cost %.2fx the plain chunk"
          % (pt["a_chunk_ms"] / f["chunk_ms"], pt["b_chunk_ms"] / f["chunk_ms"], pt["b_chunk_ms"] / q8["chunk_ms"],
             f["prefix_ms"] / q8["prefix_ms"], f["step_ms"] / q8["step_ms"], pt["vit_frame_ms"] / f["vit_frame_ms"],
             sizes["q4_0"] / sizes["f32"], pt["a_chunk_mpg_ms"] / m["chunk_ms"], m["chunk_ms"] / f["chunk_ms"]))


if __name__ == "__main__":
    main()
