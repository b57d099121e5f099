"""The intercept toy task (examples/toy_task/): its floor and ceiling hold (the scripted expert
nearly always catches the ball, chasing its current position mostly fails, random actions
almost never succeed), the expert's demonstrations are valid episodes in the HDF5 layout, and
bh07-train's reader takes them with the task's mapping (its dump tool: windows, statistics)."""
import os
import subprocess
import sys

import h5py
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "..", "examples", "toy_task"))
import evaluate  # noqa: E402
import record  # noqa: E402
import world as W  # noqa: E402

WORK = os.environ.get("BH07_WORKDIR", "/tmp/bh07_toy_work")
DUMP = os.environ.get("BH07_DATASET_DUMP", "")


def test_floor_and_ceiling():
    b = evaluate.baselines(300, 10 ** 6)
    print({k: round(float(v), 3) for k, v in b.items()})
    assert b["expert"] >= 0.97, b
    assert b["chase"] <= 0.45, b  # anticipation is what wins
    assert b["random"] <= 0.13, b


def test_world_rules():
    w = W.World(3)
    assert w.instruction in ("catch the red ball", "catch the blue ball")
    img = w.render()
    assert img.shape == (W.SIDE, W.SIDE, 3) and img.dtype == np.uint8
    for c, rgb in W.COLORS.items():
        assert (img.reshape(-1, 3) == rgb).all(1).any(), f"no {c} pixels"
    for _ in range(200):  # balls stay inside the square
        for c in w.balls:
            w.balls[c] = list(W.bounce(*w.balls[c]))
            assert (0 <= w.balls[c][0]).all() and (w.balls[c][0] <= 1).all()


def test_recorded_demos_are_readable():
    os.makedirs(WORK, exist_ok=True)
    path = os.path.join(WORK, "toy.hdf5")
    eps = [record.expert_episode(i) for i in range(12)]
    record.write_demos(path, eps)
    with h5py.File(path) as f:
        assert len(f["data"]) == 12
        g = f["data/demo_3"]
        L = len(eps[3]["actions"])
        assert g["obs/agentview_rgb"].shape == (L, W.SIDE, W.SIDE, 3)
        assert g["obs/agent_pos"].shape == (L, 2) and g["actions"].shape == (L, 2)
        assert g.attrs["instruction"] == eps[3]["instruction"]
        np.testing.assert_array_equal(g["obs/agentview_rgb"][0], eps[3]["frames"][0])
    if not DUMP:
        print("SKIP: the reader check (BH07_DATASET_DUMP unset: no HDF5 in this build)")
        return
    # the tiny model's shape: 2 views, 2 frames, chunk 8, 200 action and state slots
    r = subprocess.run([DUMP, path, os.path.join(HERE, "..", "..", "examples", "toy_task", "mapping.txt"),
                        "2", "2", "8", "200", "200", WORK, "0"], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    stats = open(os.path.join(WORK, "stats.txt")).read().split("\n")
    steps = sum(len(e["actions"]) for e in eps)
    assert stats[0] == f"windows {steps} demos 12"
    assert sum(1 for l in stats if l.startswith("action ")) == 2
    assert sum(1 for l in stats if l.startswith("state ")) == 2
