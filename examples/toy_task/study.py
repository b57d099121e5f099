"""The study of issue 10: does H0.7's latent alignment help on a task that needs anticipation?

Three policies of one size (the `toy` preset) trained on the same expert demonstrations:
  h07      latent queries + posterior branch + every loss term (bh07-train's defaults)
  plain    the same backbone without latent queries: no posterior, flow matching alone
  no_align h07 with w_align = 0 (the posterior still trains, but nothing ties it to the prior)
each for several seeds, each evaluated in closed loop through libbh07's Python binding on the
same episodes, with the random and scripted-expert policies as floor and ceiling. Writes, under
--out: the table (study.md), loss curves of every term (losses.png), one rollout per variant
(filmstrip_<variant>.png), and every run's log, state and model.

  python3 examples/toy_task/study.py [--build build] [--out build/toy_study] [--seeds 3]
      [--episodes 200] [--steps 8000] [--demos 1000] [--jobs 2]

Two runs train at a time, one thread each (results do not depend on the thread count)."""
import argparse
import json
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.abspath(os.path.join(HERE, "..", ".."))
TOKENIZER = os.path.join(ROOT, "tests", "fixtures", "qwen3_296.tokenizer.json")
VARIANTS = {  # name: (convert flags, train flags)
    "h07": ([], []),
    "plain": (["--latents", "0"], []),
    "no_align": ([], ["--set", "w_align=0"]),
}
TERMS = ("fm_prior", "fm_post", "align", "norm", "rank")


def sh(cmd, log=None):
    with open(log, "w") if log else open(os.devnull, "w") as out:
        r = subprocess.run(cmd, stdout=out, stderr=subprocess.STDOUT)
    if r.returncode:
        tail = open(log).read()[-2000:] if log else ""
        raise SystemExit(f"failed ({r.returncode}): {' '.join(cmd)}\n{tail}")


def train_one(build, out, demos, variant, seed, args):
    """Converts the initial model, trains, exports; returns the exported model's path."""
    conv, extra = VARIANTS[variant]
    tag = f"{variant}_s{seed}"
    init, state, model = (os.path.join(out, f"{tag}_{k}.gguf") for k in ("init", "state", "model"))
    log = os.path.join(out, f"{tag}.jsonl")
    if os.path.exists(model) and not args.retrain:
        return model
    sh([os.path.join(build, "bh07-convert"), "--random", "toy", init, "--seed", str(seed),
        "--tokenizer", TOKENIZER, "--quiet"] + conv)
    if os.path.exists(log):
        os.remove(log)
    t0 = time.time()
    sh([os.path.join(build, "bh07-train"), "--model", init, "--data", f"hdf5:{demos}",
        "--map", os.path.join(HERE, "mapping.txt"), "--steps", str(args.steps), "--batch",
        str(args.batch), "--lr", str(args.lr), "--seed", str(seed), "--threads", "1", "--log", log,
        "--save", state] + extra, os.path.join(out, f"{tag}.train.txt"))
    sh([os.path.join(build, "bh07-train"), "export", state, model])
    print(f"  trained {tag}: {args.steps} steps in {time.time() - t0:.0f} s", flush=True)
    return model


def loss_curves(out, runs, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, len(TERMS), figsize=(3.2 * len(TERMS), 2.8))
    colors = {"h07": "tab:red", "plain": "tab:blue", "no_align": "tab:green"}
    for variant, seeds in runs.items():
        for i, seed in enumerate(seeds):
            rows = [json.loads(x) for x in open(os.path.join(out, f"{variant}_s{seed}.jsonl"))]
            step = np.array([r["step"] for r in rows])
            for ax, term in zip(axes, TERMS):
                if variant == "plain" and term != "fm_prior":
                    continue  # a plain VLA has no posterior, no latents: nothing to plot
                y = np.array([r[term] for r in rows])
                k = max(1, len(y) // 100)  # a moving mean over 1 % of the run
                ys = np.convolve(y, np.ones(k) / k, mode="valid")
                ax.plot(step[k - 1:], ys, color=colors[variant], lw=0.8, alpha=0.8,
                        label=variant if i == 0 else None)
    for ax, term in zip(axes, TERMS):
        ax.set_title(term, fontsize=9)
        ax.set_xlabel("step", fontsize=8)
        ax.tick_params(labelsize=7)
        if term.startswith("fm") or term == "align":
            ax.set_yscale("log")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--build", default=os.path.join(ROOT, "build"))
    ap.add_argument("--out", default=os.path.join(ROOT, "build", "toy_study"))
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--demos", type=int, default=1000)
    ap.add_argument("--steps", type=int, default=8000)
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--variants", default=",".join(VARIANTS))
    ap.add_argument("--retrain", action="store_true", help="train even where a model exists")
    args = ap.parse_args()
    build, out = os.path.abspath(args.build), os.path.abspath(args.out)
    os.makedirs(out, exist_ok=True)
    os.environ["BH07_LIBRARY"] = os.path.join(build, "libbh07.so.1")
    sys.path.insert(0, HERE)
    import evaluate
    import record
    t0 = time.time()
    demos = os.path.join(out, f"demos_{args.demos}.hdf5")
    if not os.path.exists(demos):
        record.main([demos, "--episodes", str(args.demos), "--seed", "0"])
    variants = args.variants.split(",")
    runs = {v: list(range(1, args.seeds + 1)) for v in variants}
    jobs = [(v, s) for s in runs[variants[0]] for v in variants]
    print(f"training {len(jobs)} policies ({args.steps} steps, batch {args.batch}), "
          f"{args.jobs} at a time", flush=True)
    with ThreadPoolExecutor(args.jobs) as pool:
        models = dict(zip(jobs, pool.map(lambda j: train_one(build, out, demos, *j, args), jobs)))
    print(f"trained in {time.time() - t0:.0f} s; evaluating {args.episodes} episodes each",
          flush=True)

    def score(job):
        v, s = job
        film = os.path.join(out, f"filmstrip_{v}.png") if s == runs[v][0] else None
        return evaluate.evaluate(models[job], args.episodes, 10 ** 6, 4, film)
    with ThreadPoolExecutor(args.jobs) as pool:
        rates = dict(zip(jobs, pool.map(score, jobs)))
    # The scripted floor and ceiling cost nothing: over at least 1000 episodes (the first
    # `episodes` of them are the policies'), so that a 10 % bar is not read off 200 coin flips.
    n_base = max(args.episodes, 1000)
    base = evaluate.baselines(n_base, 10 ** 6)

    lines = [f"| policy | success over {args.episodes} episodes (mean ± std over seeds) | per seed |",
             "|---|---|---|"]
    for v in variants:
        r = np.array([rates[(v, s)] for s in runs[v]]) * 100
        lines.append(f"| {v} | {r.mean():.1f} ± {r.std():.1f} % | "
                     f"{', '.join(f'{x:.1f}' for x in r)} |")
    for k, what in (("random", "random actions"), ("chase", "chasing (no foresight)"),
                    ("expert", "scripted expert")):
        lines.append(f"| {what} | {100 * base[k]:.1f} % over {n_base} episodes | |")
    table = "\n".join(lines)
    loss_curves(out, runs, os.path.join(out, "losses.png"))
    with open(os.path.join(out, "study.md"), "w") as f:
        f.write(f"{table}\n\n{len(jobs)} policies, `toy` preset, {args.demos} demos, "
                f"{args.steps} steps of batch {args.batch}, lr {args.lr}; "
                f"{time.time() - t0:.0f} s in all.\n")
    print(table)
    print(f"wrote {out}/study.md, losses.png, filmstrip_*.png ({time.time() - t0:.0f} s in all)")


if __name__ == "__main__":
    main()
