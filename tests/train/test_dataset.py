"""The HDF5 dataset reader (src/train/data/) against files written by h5py: windows at episode
edges (frames repeated before the start, future frames clamped at the end), actions padded and
masked, state slots, statistics (numpy's mean, std and percentiles), the loader's order (each
window once per epoch, batches equal to the windows they name), and bad files, each refused with
a message naming the demo and the key. Run by ctest (train_dataset) with BH07_DATASET_DUMP set."""
import os
import subprocess

import h5py
import numpy as np
import pytest

DUMP = os.environ.get("BH07_DATASET_DUMP", "build/tests/bh07_dataset_dump")
WORK = os.environ.get("BH07_WORKDIR", "/tmp/bh07_dataset_work")
V, H, T, A, SD = 2, 3, 4, 10, 12  # the model: views, frames, chunk, action and state slots
W_, H_ = 6, 5                      # camera size


def write(path, demos, instruction="pick the red cube", **bad):
    """demos: list of lengths; images encode (demo, step, view) so windows can be checked."""
    rng = np.random.default_rng(0)
    with h5py.File(path, "w") as f:
        data = f.create_group("data")
        data.attrs["instruction"] = "group instruction"
        truth = []
        for d, L in enumerate(demos):
            g = data.create_group(f"demo_{d}")
            if instruction is not None:
                g.attrs["instruction"] = f"{instruction} {d}"
            obs = g.create_group("obs")
            for v, cam in enumerate(["agentview_rgb", "wrist_rgb"]):
                img = np.zeros((L, H_, W_, 3), np.uint8)
                for t in range(L):
                    img[t] = (d * 50 + t * 3 + v) % 256
                img[:, 0, 0, 0] = np.arange(L) % 256
                if bad.get("float_images") and v == 1:
                    obs.create_dataset(cam, data=img.astype(np.float32))
                else:
                    obs.create_dataset(cam, data=img)
            eef = rng.standard_normal((L, 3)).astype(np.float32)
            grip = rng.standard_normal((L,)).astype(np.float64)
            if bad.get("short_state") and d == 1:
                eef = eef[:-1]
            obs.create_dataset("eef_pos", data=eef)
            obs.create_dataset("gripper", data=grip)
            act = rng.standard_normal((L, 7)).astype(np.float32)
            g.create_dataset("actions", data=act)
            truth.append(dict(eef=eef, grip=grip, act=act, L=L))
    return truth


MAPPING = """# two cameras, a 3-d position and a gripper scalar, 7-d actions from slot 2
view.0 = agentview_rgb
view.1 = wrist_rgb
state.eef_pos = 4
state.gripper = 9
actions = 2
frame_stride = 2
future = 1, 3
"""


def run(h5, mapping, windows=(), expect_ok=True):
    os.makedirs(WORK, exist_ok=True)
    mp = os.path.join(WORK, "map.txt")
    open(mp, "w").write(mapping)
    r = subprocess.run([DUMP, h5, mp, str(V), str(H), str(T), str(A), str(SD), WORK] +
                       [str(w) for w in windows], capture_output=True, text=True)
    if expect_ok:
        assert r.returncode == 0, r.stdout + r.stderr
    return r


def load(name, dtype):
    return np.fromfile(os.path.join(WORK, name), dtype=dtype)


def test_windows_masks_and_statistics():
    os.makedirs(WORK, exist_ok=True)
    h5 = os.path.join(WORK, "demos.hdf5")
    truth = write(h5, [5, 3])
    index = [(d, t) for d, x in enumerate(truth) for t in range(x["L"])]
    r = run(h5, MAPPING, windows=range(len(index)))
    for w, (d, t) in enumerate(index):
        L = truth[d]["L"]
        frames = load(f"w{w}_frames.u8", np.uint8).reshape(H * V, H_, W_, 3)
        for fr in range(H):  # oldest first, 2 steps apart, repeating the first frame
            step = max(0, t - (H - 1 - fr) * 2)
            for v in range(V):
                img = frames[fr * V + v]
                assert img[1, 1, 0] == (d * 50 + step * 3 + v) % 256, (w, fr, v)
                assert img[0, 0, 0] == step
        future = load(f"w{w}_future.u8", np.uint8).reshape(2 * V, H_, W_, 3)
        for o, off in enumerate([1, 3]):
            for v in range(V):
                assert future[o * V + v][0, 0, 0] == min(t + off, L - 1)
        state = load(f"w{w}_state.f32", np.float32)
        expect = np.zeros(SD, np.float32)
        expect[4:7] = truth[d]["eef"][t]
        expect[9] = np.float32(truth[d]["grip"][t])
        np.testing.assert_array_equal(state, expect)
        actions = load(f"w{w}_actions.f32", np.float32).reshape(T, A)
        mask = load(f"w{w}_mask.f32", np.float32).reshape(T, A)
        for r_ in range(T):
            live = t + r_ < L
            np.testing.assert_array_equal(actions[r_, 2:9], truth[d]["act"][t + r_] if live else 0)
            assert (mask[r_, 2:9] == (1 if live else 0)).all()
            assert (mask[r_, :2] == 0).all() and (mask[r_, 9:] == 0).all()
        text = load(f"w{w}_text.i32", np.int32)
        assert bytes(text.astype(np.uint8)).decode() == f"pick the red cube {d}"
    # statistics per used slot, as numpy computes them
    stats = open(os.path.join(WORK, "stats.txt")).read().split("\n")
    assert stats[0] == "windows 8 demos 2"
    act = np.concatenate([x["act"] for x in truth])
    eef = np.concatenate([x["eef"] for x in truth])
    rows = {(l.split()[0], int(l.split()[1])): [float(v) for v in l.split()[2:]] for l in stats[1:] if l}
    assert sorted(k for k in rows if k[0] == "action") == [("action", c) for c in range(2, 9)]
    assert sorted(k for k in rows if k[0] == "state") == [("state", c) for c in (4, 5, 6, 9)]
    for c in range(7):
        col = act[:, c].astype(np.float64)
        want = [col.mean(), col.std(), np.percentile(col, 1), np.percentile(col, 99)]
        np.testing.assert_allclose(rows[("action", c + 2)], want, rtol=1e-4, atol=1e-5)
    for c in range(3):
        col = eef[:, c].astype(np.float64)
        want = [col.mean(), col.std(), np.percentile(col, 1), np.percentile(col, 99)]
        np.testing.assert_allclose(rows[("state", c + 4)], want, rtol=1e-4, atol=1e-5)
    # the loader: its batches are the windows it names (checked inside), each epoch a permutation
    line = [l for l in r.stdout.splitlines() if l.startswith("epoch orders:")][0]
    order = [int(x) for x in line.split(":")[1].split()]
    n = len(index)
    assert sorted(order[:n]) == list(range(n)) and sorted(order[n:]) == list(range(n))
    assert order[:n] != order[n:], "two epochs in the same order"



def test_normalisation_with_the_data_statistics():
    """normalize* in the mapping: windows carry the normalised values (numpy's formulas over the
    whole dataset's min/max and percentiles), masked rows stay 0."""
    os.makedirs(WORK, exist_ok=True)
    h5 = os.path.join(WORK, "norm.hdf5")
    truth = write(h5, [5, 3])
    mapping = MAPPING + "normalize = min_max\nnormalize.state.gripper = binary\n" \
                        "normalize.actions = q99\nembodiment = arm\n"
    run(h5, mapping, windows=range(8))
    eef = np.concatenate([x["eef"] for x in truth]).astype(np.float32)
    act = np.concatenate([x["act"] for x in truth]).astype(np.float32)
    lo, hi = eef.min(0), eef.max(0)
    q01 = np.percentile(act.astype(np.float64), 1, axis=0).astype(np.float32)
    q99 = np.percentile(act.astype(np.float64), 99, axis=0).astype(np.float32)
    f = np.float32
    w = 0
    for d, x in enumerate(truth):
        for t in range(x["L"]):
            state = load(f"w{w}_state.f32", np.float32)
            want = f(2) * ((x["eef"][t] - lo) / (hi - lo)) - f(1)
            np.testing.assert_allclose(state[4:7], want, rtol=0, atol=2e-7)
            assert state[9] == (1.0 if np.float32(x["grip"][t]) > 0.5 else 0.0)
            actions = load(f"w{w}_actions.f32", np.float32).reshape(T, A)
            for r_ in range(T):
                if t + r_ < x["L"]:
                    y = np.clip(f(2) * ((x["act"][t + r_] - q01) / (q99 - q01)) - f(1), -1, 1)
                    np.testing.assert_allclose(actions[r_, 2:9], y, rtol=0, atol=2e-6)
                else:
                    assert (actions[r_] == 0).all()
            w += 1
    # what is wrong is refused by name
    r = run(h5, MAPPING + "normalize = scale\n", expect_ok=False)
    assert r.returncode != 0 and "normalize" in r.stdout + r.stderr
    r = run(h5, MAPPING + "normalize.state.nothing = q99\n", expect_ok=False)
    assert r.returncode != 0 and "state.nothing" in r.stdout + r.stderr
    r = run(h5, MAPPING + "embodiment = two words\n", expect_ok=False)
    assert r.returncode != 0 and "embodiment" in r.stdout + r.stderr


@pytest.mark.parametrize("case,expect", [
    ("missing_camera", "demo_0: obs/front_rgb: no dataset data/demo_0/obs/front_rgb"),
    ("short_state", "demo_1: obs/eef_pos: not [3, D] like the actions"),
    ("empty_demo", "demo_1: actions: an empty demo"),
    ("float_images", "demo_0: obs/wrist_rgb: not uint8 [5, H, W, 3]"),
    ("no_instruction", "OK"),
    ("truncated", "truncated"),
    ("unknown_key", "unknown mapping key 'camera.0'"),
    ("too_many_views", "the mapping names 3 views; the model has 2"),
    ("action_slots", "actions: 7 columns from slot 5 pass the model's 10 action slots"),
    ("stride_0", "frame_stride: '0' is not 1 .. 1000"),
    ("future_65", "future: offsets 1 .. 100000, at most 64 of them"),
    ("future_nan", "future: offsets 1 .. 100000"),
    ("slot_max", "state.gripper: the slot is not 0 .. 4096"),
    ("slot_past_model", "state.gripper: slot 12 is past the model's 12 state slots"),
    ("overlap", "obs/gripper: state slot 5 is another key's too"),
])
def test_bad_input_is_refused_by_name(case, expect):
    os.makedirs(WORK, exist_ok=True)
    h5 = os.path.join(WORK, f"bad_{case}.hdf5")
    mapping = MAPPING
    if case == "missing_camera":
        write(h5, [5, 3])
        mapping = mapping.replace("view.1 = wrist_rgb", "view.1 = front_rgb")
    elif case == "short_state":
        write(h5, [5, 3], short_state=True)
    elif case == "empty_demo":
        write(h5, [5, 0])
    elif case == "float_images":
        write(h5, [5, 3], float_images=True)
    elif case == "no_instruction":  # the data group's attribute is the fallback
        write(h5, [5, 3], instruction=None)
    elif case == "truncated":
        write(h5, [5, 3])
        size = os.path.getsize(h5)
        with open(h5, "r+b") as f:
            f.truncate(size // 3)
    elif case == "unknown_key":
        write(h5, [5, 3])
        mapping += "camera.0 = x\n"
    elif case == "too_many_views":
        write(h5, [5, 3])
        mapping += "view.2 = wrist_rgb\n"
    elif case == "action_slots":
        write(h5, [5, 3])
        mapping = mapping.replace("actions = 2", "actions = 5")
    elif case == "stride_0":
        write(h5, [5, 3])
        mapping = mapping.replace("frame_stride = 2", "frame_stride = 0")
    elif case == "future_65":
        write(h5, [5, 3])
        mapping = mapping.replace("future = 1, 3", "future = " + ", ".join(["1"] * 65))
    elif case == "future_nan":
        write(h5, [5, 3])
        mapping = mapping.replace("future = 1, 3", "future = nan")
    elif case == "slot_max":
        write(h5, [5, 3])
        mapping = mapping.replace("state.gripper = 9", "state.gripper = 4294967295")
    elif case == "slot_past_model":
        write(h5, [5, 3])
        mapping = mapping.replace("state.gripper = 9", "state.gripper = 12")
    elif case == "overlap":
        write(h5, [5, 3])
        mapping = mapping.replace("state.gripper = 9", "state.gripper = 5")
    r = run(h5, mapping, windows=[0], expect_ok=(expect == "OK"))
    if expect == "OK":
        text = load("w0_text.i32", np.int32)
        assert bytes(text.astype(np.uint8)).decode() == "group instruction"
        return
    assert r.returncode == 3, r.stdout + r.stderr
    assert expect in r.stdout, r.stdout
