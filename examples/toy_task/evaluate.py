"""Closed-loop episodes of the intercept task, the policy run by libbh07 through the Python
binding (the bh07 package, bindings/python): every step the frame window (into every view) and the
agent's position go in; every EXECUTE steps an action chunk comes out and its first rows are
executed. The window is the model's n_frames frames STRIDE steps apart, ending now (before the
start: the first frame), as bh07-train's frame_stride cut them from the demos.
Also the floor and ceiling: random actions and the scripted expert.

  python3 evaluate.py MODEL.gguf [--episodes N] [--seed S] [--execute K] [--stride S]
                     [--filmstrip OUT.png]
  python3 evaluate.py --baselines [--episodes N]"""
import argparse
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "..", "bindings", "python"))
import world as W  # noqa: E402


def policy_episode(session, info, seed, execute, stride, frames=None):
    w = W.World(seed)
    session.reset()
    session.push_text(w.instruction)
    chunk, at = None, 0
    state = np.zeros(info.state_dim, np.float32)
    seen = []
    while not w.done:
        seen.append(w.render())
        if frames is not None:
            frames.append(seen[-1])
        for k in range(info.n_frames - 1, -1, -1):  # oldest first
            img = seen[max(0, len(seen) - 1 - k * stride)]
            for v in range(info.n_views):
                session.push_image(v, img)
        state[:2] = w.state()
        session.push_state(state)
        if chunk is None or at >= execute:
            session.forward_latents()
            chunk, at = session.sample(seed=seed * 1000 + w.t), 0
        w.step(chunk[at, :2])
        at += 1
    return w.success


def evaluate(model_path, episodes, seed, execute, filmstrip=None, stride=1):
    import bh07
    model = bh07.Model(model_path)
    info = model.info
    wins = []
    with model.session(n_threads=1) as s:
        for i in range(episodes):
            frames = [] if (filmstrip and i == 0) else None
            wins.append(policy_episode(s, info, seed + i, execute, stride, frames))
            if frames is not None:
                save_filmstrip(filmstrip, frames, f"{os.path.basename(model_path)}: "
                               f"{W.World(seed + i).instruction}, {'caught' if wins[-1] else 'missed'}")
    return float(np.mean(wins))


def save_filmstrip(path, frames, title, every=3):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    pick = frames[::every][:10]
    fig, axes = plt.subplots(1, len(pick), figsize=(1.4 * len(pick), 1.8))
    for ax, img, k in zip(np.atleast_1d(axes), pick, range(0, len(frames), every)):
        ax.imshow(img)
        ax.set_title(f"t={k}", fontsize=7)
        ax.axis("off")
    fig.suptitle(title, fontsize=8)
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)


def baselines(episodes, seed):
    rng = np.random.default_rng(seed)
    seeds = range(seed, seed + episodes)
    return {"expert": np.mean([W.run(s, W.expert_action) for s in seeds]),
            "chase": np.mean([W.run(s, W.chase_action) for s in seeds]),
            "random": np.mean([W.run(s, lambda w: W.random_action(w, rng)) for s in seeds])}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("model", nargs="?")
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--seed", type=int, default=10 ** 6)  # away from the demos' seeds
    ap.add_argument("--execute", type=int, default=4)
    ap.add_argument("--stride", type=int, default=1, help="the mapping's frame_stride")
    ap.add_argument("--filmstrip")
    ap.add_argument("--baselines", action="store_true")
    args = ap.parse_args()
    if args.stride < 1 or args.execute < 1 or args.episodes < 1:
        ap.error("--stride, --execute and --episodes must be at least 1")
    if args.baselines or not args.model:
        for k, v in baselines(args.episodes, args.seed).items():
            print(f"{k:8s} {100 * v:5.1f} % of {args.episodes} episodes")
        return
    rate = evaluate(args.model, args.episodes, args.seed, args.execute, args.filmstrip, args.stride)
    print(f"{os.path.basename(args.model)}: {100 * rate:.1f} % of {args.episodes} episodes")


if __name__ == "__main__":
    main()
