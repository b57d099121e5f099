"""The intercept toy task (examples/toy_task/): its floor and ceiling hold (the scripted expert
nearly always catches the ball, chasing its current position mostly fails, random actions
almost never succeed), the expert's demonstrations are valid episodes in the HDF5 layout, and
bh07-train's reader takes them with the task's mapping (its dump tool: windows, statistics), and
the study script runs end to end at a toy size."""
import json
import os
import subprocess
import sys

import h5py
import numpy as np
import pytest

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
    assert b["chase"] <= 0.05, b  # anticipation is what wins
    assert b["random"] <= 0.10, b


def test_world_rules():
    w = W.World(3)
    assert w.instruction in ("catch the red ball", "catch the blue ball")
    img = w.render()
    assert img.shape == (W.SIDE, W.SIDE, 3) and img.dtype == np.uint8
    for c, rgb in W.COLORS.items():
        assert (img.reshape(-1, 3) == rgb).all(1).any(), f"no {c} pixels"
    for _ in range(200):  # balls keep their orbits, inside the square, at BALL_SPEED a step
        before = {c: w.position(c) for c in W.COLORS}
        w.step([0, 0])
        w.done = False
        for c in W.COLORS:
            p = w.position(c)
            assert (0 <= p).all() and (p <= 1).all()
            assert abs(np.linalg.norm(p - W.CENTER) - w.orbits[c][0]) < 1e-9
            assert abs(np.linalg.norm(p - before[c]) - W.BALL_SPEED) < 2e-3  # a chord of the arc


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
    # the toy model's shape: 1 view, 2 frames, chunk 8, 200 action and state slots
    r = subprocess.run([DUMP, path, os.path.join(HERE, "..", "..", "examples", "toy_task", "mapping.txt"),
                        "1", "2", "8", "200", "200", WORK, "0"], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    stats = open(os.path.join(WORK, "stats.txt")).read().split("\n")
    steps = sum(len(e["actions"]) for e in eps)
    assert stats[0] == f"windows {steps} demos 12"
    assert sum(1 for l in stats if l.startswith("action ")) == 2
    assert sum(1 for l in stats if l.startswith("state ")) == 2


def test_the_study_runs_end_to_end():
    """examples/toy_task/study.py at a toy size: demos recorded, the three variants converted,
    trained, exported and run in closed loop through libbh07, the table and figures written,
    each variant's log with its own terms (the plain VLA's posterior terms zero, H0.7's not, and
    no_align's alignment untrained)."""
    build = os.environ.get("BH07_BUILD_DIR", "")
    if not DUMP or not build:
        pytest.skip("the study needs bh07-train with HDF5 (BH07_DATASET_DUMP, BH07_BUILD_DIR unset)")
    pytest.importorskip("matplotlib", reason="python3-matplotlib draws the study's figures")
    out = os.path.join(WORK, "study")
    r = subprocess.run([sys.executable, os.path.join(HERE, "..", "..", "examples", "toy_task", "study.py"),
                        "--build", build, "--out", out, "--seeds", "1", "--steps", "20",
                        "--episodes", "3", "--demos", "12", "--retrain"],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    table = open(os.path.join(out, "study.md")).read()
    for row in ("| h07 |", "| plain |", "| no_align |", "| random actions |", "| scripted expert |"):
        assert row in table, table
    for png in ("losses.png", "filmstrip_h07.png", "filmstrip_plain.png", "filmstrip_no_align.png"):
        with open(os.path.join(out, png), "rb") as f:
            assert f.read(8) == b"\x89PNG\r\n\x1a\n", png
    logs = {v: [json.loads(l) for l in open(os.path.join(out, f"{v}_s1.jsonl"))]
            for v in ("h07", "plain", "no_align")}
    assert all(len(x) == 20 for x in logs.values())
    assert all(l["fm_post"] == 0 and l["align"] == 0 for l in logs["plain"])
    assert all(l["fm_post"] > 0 and l["align"] > 0 for l in logs["h07"])
    # w_align 0: the alignment term is still measured but trains nothing, so it differs from h07's
    assert logs["no_align"][-1]["align"] != logs["h07"][-1]["align"]


def test_the_seam_study_runs():
    """examples/toy_task/seams.py on a random toy model for a few episodes: the three modes run
    in closed loop, the naive one holds the robot while it infers (60 ms: 3 ticks per chunk), the
    chunkers do not after their first chunk, and bad counts are refused."""
    build = os.environ.get("BH07_BUILD_DIR", "")
    if not build:
        pytest.skip("needs the build (BH07_BUILD_DIR unset)")
    os.makedirs(WORK, exist_ok=True)
    model = os.path.join(WORK, "seams_toy.gguf")
    subprocess.run([os.path.join(build, "bh07-convert"), "--random", "toy", model, "--seed", "3",
                    "--quiet", "--tokenizer",
                    os.path.join(HERE, "..", "fixtures", "qwen3_296.tokenizer.json")], check=True)
    script = os.path.join(HERE, "..", "..", "examples", "toy_task", "seams.py")
    env = dict(os.environ, BH07_LIBRARY=os.path.join(build, "libbh07.so.1"))
    r = subprocess.run([sys.executable, script, model, "--episodes", "4"], capture_output=True,
                       text=True, env=env, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    rows = {l.split()[0]: l.split() for l in r.stdout.splitlines()[2:]}
    assert sorted(rows) == ["chunker", "naive", "stitch"], r.stdout
    held = {m: float(v[-1]) for m, v in rows.items()}
    assert held["naive"] >= 3 * 4 and held["chunker"] < held["naive"], r.stdout
    r = subprocess.run([sys.executable, script, model, "--episodes", "0"], capture_output=True,
                       text=True, env=env)
    assert r.returncode == 2, r.stderr


@pytest.mark.parametrize("flag", ["--stride", "--execute", "--episodes"])
def test_evaluate_refuses_counts_below_one(flag):
    r = subprocess.run([sys.executable, os.path.join(HERE, "..", "..", "examples", "toy_task", "evaluate.py"),
                        "--baselines", flag, "0"], capture_output=True, text=True)
    assert r.returncode == 2 and "must be at least 1" in r.stderr, r.stderr
