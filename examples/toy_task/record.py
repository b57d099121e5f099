"""Demonstrations of the intercept task by the scripted expert, in the robomimic / LIBERO HDF5
layout bh07-train reads (--data hdf5:FILE with mapping.txt):

  data/demo_N/obs/agentview_rgb  uint8 [L, 64, 64, 3]   the frame before each action
  data/demo_N/obs/agent_pos      float32 [L, 2]
  data/demo_N/actions            float32 [L, 2]         the expert's velocity
  data/demo_N attribute instruction                     "catch the red ball"

write_demos() is the writer to copy when converting your own logs.

  python3 record.py OUT.hdf5 [--episodes N] [--seed S]"""
import argparse

import h5py
import numpy as np

import world as W


def write_demos(path, episodes):
    """episodes: list of dict(frames [L, H, W, 3] uint8, state [L, D], actions [L, A],
    instruction str). Writes the layout above (compressed frames)."""
    with h5py.File(path, "w") as f:
        data = f.create_group("data")
        for i, e in enumerate(episodes):
            g = data.create_group(f"demo_{i}")
            g.attrs["instruction"] = e["instruction"]
            g.create_dataset("obs/agentview_rgb", data=np.asarray(e["frames"], np.uint8),
                             compression="gzip", compression_opts=1, chunks=(1,) + np.shape(e["frames"])[1:])
            g.create_dataset("obs/agent_pos", data=np.asarray(e["state"], np.float32))
            g.create_dataset("actions", data=np.asarray(e["actions"], np.float32))
        data.attrs["total"] = sum(len(e["actions"]) for e in episodes)


def expert_episode(seed):
    w = W.World(seed)
    frames, state, actions = [], [], []
    while not w.done:
        frames.append(w.render())
        state.append(w.state())
        a = W.expert_action(w)
        actions.append(a)
        w.step(a)
    return dict(frames=frames, state=state, actions=actions, instruction=w.instruction,
                success=w.success)


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("out")
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    eps = [expert_episode(args.seed * 100003 + i) for i in range(args.episodes)]
    write_demos(args.out, eps)
    steps = sum(len(e["actions"]) for e in eps)
    print(f"{args.out}: {len(eps)} expert episodes, {steps} steps, "
          f"{100 * np.mean([e['success'] for e in eps]):.0f} % successful")


if __name__ == "__main__":
    main()
