"""Embodiments from Python: bh07-convert --embodiment with Being-H0.5-style statistics files, the
mapping and normalisation against a numpy reference of the official formulas for every mode, the
native session calls against the unified ones, and every bad input raising, never crashing."""
import json
import os
import subprocess

import numpy as np
import pytest

import bh07

MODELS = os.environ.get("BH07_TEST_MODELS", ".")
CONVERT = os.environ.get("BH07_CONVERT", "bh07-convert")
MODES = ["identity", "min_max", "q99", "mean_std", "binary"]


# --- numpy reference: BeingH/dataset/transform/state_action.py's Normalizer, in float32 ---------
def forward(mode, x, st):
    x = np.float32(x)
    f = np.float32
    if mode == "identity":
        return x
    if mode == "min_max":
        lo, hi = f(st["min"]), f(st["max"])
        return f(2) * ((x - lo) / (hi - lo)) - f(1) if lo != hi else f(0)
    if mode == "q99":
        lo, hi = f(st["q01"]), f(st["q99"])
        y = f(2) * ((x - lo) / (hi - lo)) - f(1) if lo != hi else x
        return np.clip(y, f(-1), f(1))
    if mode == "mean_std":
        m, s = f(st["mean"]), f(st["std"])
        return (x - m) / s if s != 0 else x
    if mode == "binary":
        return f(1) if x > 0.5 else f(0)
    raise ValueError(mode)


def inverse(mode, y, st):
    y = np.float32(y)
    f = np.float32
    if mode == "identity":
        return y
    if mode in ("min_max", "q99"):
        lo, hi = (f(st["min"]), f(st["max"])) if mode == "min_max" else (f(st["q01"]), f(st["q99"]))
        return (y + f(1)) / f(2) * (hi - lo) + lo
    if mode == "mean_std":
        return y * f(st["std"]) + f(st["mean"])
    if mode == "binary":
        return f(1) if y > 0.5 else f(0)
    raise ValueError(mode)


def stats(rng, n, degenerate=False):
    lo = rng.uniform(-3, 0, n)
    hi = lo + (0 if degenerate else rng.uniform(0.5, 4, n))
    mean = rng.uniform(-1, 1, n)
    std = np.zeros(n) if degenerate else rng.uniform(0.1, 2, n)
    return {"min": lo.tolist(), "max": hi.tolist(), "mean": mean.tolist(), "std": std.tolist(),
            "q01": (lo + 0.1 * (hi - lo)).tolist(), "q99": (hi - 0.1 * (hi - lo)).tolist()}


# Keys: one per mode on each side, plus degenerate statistics (min == max, q01 == q99, std == 0).
STATE_KEYS = [("s_" + m, m, 3 * i, 3) for i, m in enumerate(MODES)] + \
             [("s_flat_" + m, m, 20 + 2 * i, 2) for i, m in enumerate(["min_max", "q99", "mean_std"])]
ACTION_KEYS = [("a_" + m, m, 40 + 2 * i, 2) for i, m in enumerate(MODES)] + \
              [("a_flat_" + m, m, 60 + i, 1) for i, m in enumerate(["min_max", "q99", "mean_std"])]


def metadata(seed):
    rng = np.random.default_rng(seed)
    side = lambda keys: {k: stats(rng, n, "flat" in k) for k, _, _, n in keys}  # noqa: E731
    return {"statistics": {"state": side(STATE_KEYS), "action": side(ACTION_KEYS)}}


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("emb")
    merged, task, embodiment = metadata(1), metadata(2), metadata(3)
    task["stats_level"], embodiment["stats_level"] = "task", "embodiment"
    (d / "robo_metadata.json").write_text(json.dumps({
        "robo": merged,
        "robo_variants": {"emb_first": embodiment, "task_a": task}}))
    (d / "legacy_metadata.json").write_text(json.dumps({"legacy": {"inner": metadata(4)}}))
    entry = lambda name, **kw: dict(  # noqa: E731
        name=name, statistics="robo_metadata.json",
        state=[{"key": k, "slots": [a, a + n], "mode": m} for k, m, a, n in STATE_KEYS],
        action=[{"key": k, "slots": [a, a + n], "mode": m} for k, m, a, n in ACTION_KEYS], **kw)
    spec = {"embodiments": [
        entry("merged", variant="merged"),
        entry("named", variant="task_a"),
        entry("auto"),                                   # the first variant: emb_first
        entry("task", stats_selection="task"),
        entry("by_embodiment", stats_selection="embodiment"),
        entry("top", stats_selection="default"),
        entry("unknown_variant", variant="nope", stats_selection="task"),
        dict(entry("legacy"), statistics="legacy_metadata.json"),
    ]}
    (d / "emb.json").write_text(json.dumps(spec))
    out = d / "tiny_emb.gguf"
    subprocess.run([CONVERT, "--embodiment", str(d / "emb.json"),
                    os.path.join(MODELS, "tiny.gguf"), str(out)], check=True)
    expect = {"merged": merged, "named": task, "auto": embodiment, "task": task,
              "by_embodiment": embodiment, "top": merged, "unknown_variant": task,
              "legacy": metadata(4)}
    return d, out, expect


@pytest.fixture(scope="module")
def model(files):
    return bh07.Model(str(files[1]))


def flat(keys, side_stats):
    """Per native dimension: (mode, slot, stats of that dimension)."""
    out = []
    for k, m, a, n in keys:
        for i in range(n):
            out.append((m, a + i, {s: v[i] for s, v in side_stats[k].items()}))
    return out


def test_statistics_are_chosen_as_the_official_policy_chooses(model, files):
    _, _, expect = files
    by_name = {e.name: e for e in model.embodiments()}
    assert sorted(by_name) == sorted(expect)
    for name, meta in expect.items():
        e = by_name[name]
        dims = flat(STATE_KEYS, meta["statistics"]["state"])
        assert e.state_dim == len(dims) and e.state_modes == [m for m, _, _ in dims]
        assert e.state_slots.tolist() == [s for _, s, _ in dims]
        for i, (m, _, st) in enumerate(dims):
            lo, hi = {"min_max": ("min", "max"), "q99": ("q01", "q99"),
                      "mean_std": ("mean", "std")}.get(m, (None, None))
            if lo:
                assert e.state_lo[i] == np.float32(st[lo]) and e.state_hi[i] == np.float32(st[hi])


@pytest.mark.parametrize("name", ["merged", "auto", "legacy"])
def test_mapping_matches_the_numpy_reference_for_every_mode(model, files, name):
    meta = files[2][name]["statistics"]
    rng = np.random.default_rng(7)
    sdims, adims = flat(STATE_KEYS, meta["state"]), flat(ACTION_KEYS, meta["action"])
    for trial in range(20):
        native = rng.uniform(-5, 5, len(sdims)).astype(np.float32)
        got = model.state_to_unified(name, native)
        want = np.zeros(model.info.state_dim, np.float32)
        for i, (m, slot, st) in enumerate(sdims):
            want[slot] = forward(m, native[i], st)
        np.testing.assert_array_equal(got, want)
        acts = rng.uniform(-5, 5, (3, len(adims))).astype(np.float32)
        uni = model.actions_to_unified(name, acts)
        back = model.actions_to_native(name, uni)
        for i, (m, slot, st) in enumerate(adims):
            for r in range(3):
                assert uni[r, slot] == forward(m, acts[r, i], st)
                assert back[r, i] == inverse(m, uni[r, slot], st)
        unmapped = np.ones(model.info.action_dim, bool)
        unmapped[[s for _, s, _ in adims]] = False
        assert not uni[:, unmapped].any()


def observe(s, native_state=None):
    s.push_tokens([3, 1, 4])
    for v in range(s.info.n_views):
        s.push_image(v, np.full((30, 40, 3), 60 + v, np.uint8))
    if native_state is None:
        s.push_state(np.zeros(s.info.state_dim, np.float32))
    else:
        s.push_native_state(native_state)
    s.forward_latents()


def test_round_trip_through_the_model(model, files):
    """native state -> unified -> model -> unified chunk -> native actions, against numpy."""
    meta = files[2]["auto"]["statistics"]
    adims = flat(ACTION_KEYS, meta["action"])
    native = np.random.default_rng(3).uniform(-2, 2, len(flat(STATE_KEYS, meta["state"])))
    a = model.session(n_threads=1)
    a.set_embodiment("auto")
    observe(a, native)
    got = a.sample_native(seed=11)
    b = model.session(n_threads=1)
    observe(b)
    b.push_state(model.state_to_unified("auto", native))
    b.forward_latents()
    uni = b.sample(seed=11)
    want = np.array([[inverse(m, uni[r, slot], st) for m, slot, st in adims]
                     for r in range(model.info.chunk_len)], np.float32)
    np.testing.assert_array_equal(got, want)
    # A native prefix is normalised, inpainted and denormalised: what comes back is the numpy
    # inverse of the numpy forward (q99 clamps, so a value outside [q01, q99] comes back on it).
    prefix = got[:2].copy()
    again = a.sample_native(seed=12, prefix=prefix)
    want = np.array([[inverse(m, forward(m, prefix[r, i], st), st)
                      for i, (m, _, st) in enumerate(adims)] for r in range(2)], np.float32)
    np.testing.assert_array_equal(again[:2], want)


def test_bad_inputs_raise_and_leave_the_session_usable(model):
    s = model.session(n_threads=1)
    with pytest.raises(bh07.Error) as e:
        s.push_native_state(np.zeros(3, np.float32))  # no embodiment yet
    assert e.value.status == bh07.STATE
    with pytest.raises(bh07.Error) as e:
        s.set_embodiment("nobody")
    assert e.value.status == bh07.NOT_FOUND and "merged" in str(e.value)
    with pytest.raises(TypeError):
        s.set_embodiment(3)
    with pytest.raises(ValueError):
        s.set_embodiment("a\0b")
    s.set_embodiment("merged")
    n = s.embodiment.state_dim
    with pytest.raises(ValueError):
        s.push_native_state(np.zeros(n + 1, np.float32))
    with pytest.raises(ValueError):
        s.push_native_state(np.zeros((1, n), np.float32))
    with pytest.raises(TypeError):
        s.push_native_state(np.zeros(n, np.int32))
    with pytest.raises(TypeError):
        s.push_native_state(["a"] * n)
    bad = np.zeros(n, np.float32)
    bad[2] = np.nan
    with pytest.raises(bh07.Error) as e:
        s.push_native_state(bad)
    assert e.value.status == bh07.INVALID_ARGUMENT
    with pytest.raises(bh07.Error) as e:
        s.sample_native()  # no forward yet
    assert e.value.status == bh07.STATE
    observe(s, np.zeros(n, np.float32)[::1])
    strided = np.zeros(2 * n, np.float64)[::2]  # non-contiguous, float64: converted
    s.push_native_state(strided)
    s.forward_latents()
    with pytest.raises(ValueError):
        s.sample_native(prefix=np.zeros((2, s.embodiment.action_dim + 1), np.float32))
    with pytest.raises(ValueError):
        s.sample_native(prefix=np.zeros((model.info.chunk_len + 1, s.embodiment.action_dim)))
    with pytest.raises(ValueError):
        model.actions_to_native("merged", np.zeros((2, 5), np.float32))
    with pytest.raises(ValueError):
        model.state_to_unified(99, np.zeros(n, np.float32))
    with pytest.raises(bh07.Error):
        model.state_to_unified("nobody", np.zeros(n, np.float32))
    assert s.sample_native(seed=1).shape == (model.info.chunk_len, s.embodiment.action_dim)


def test_the_converter_refuses_bad_files_by_name(files, tmp_path):
    d = files[0]

    def convert(spec, meta=None):
        (tmp_path / "bad.json").write_text(json.dumps(spec) if not isinstance(spec, str) else spec)
        if meta is not None:
            (tmp_path / "x_metadata.json").write_text(json.dumps(meta))
        r = subprocess.run([CONVERT, "--embodiment", str(tmp_path / "bad.json"),
                            os.path.join(MODELS, "tiny.gguf"), str(tmp_path / "out.gguf")],
                           capture_output=True, text=True)
        assert r.returncode == 1, r.stderr
        return r.stderr

    one = lambda **kw: {"embodiments": [dict(  # noqa: E731
        {"name": "r", "state": [{"key": "p", "slots": [0, 2]}],
         "action": [{"key": "a", "slots": [0, 1], "mode": "binary"}]}, **kw)]}
    assert "scale" in convert(one(action=[{"key": "a", "slots": [0, 1], "mode": "scale"}]))
    assert "needs statistics" in convert(one(action=[{"key": "a", "slots": [0, 1],
                                                      "mode": "q99"}]))
    assert "values" in convert(one(action=[{"key": "a", "slots": [0, 2], "mode": "min_max",
                                            "stats": {"min": [0], "max": [1]}}]))
    assert "slot 1" in convert(one(state=[{"key": "p", "slots": [0, 2]},
                                          {"key": "q", "slots": [1, 2]}]))
    assert "inside" in convert(one(state=[{"key": "p", "slots": [199, 201]}]))
    assert "inside" in convert(one(state=[{"key": "p", "slots": [-1, 2]}]))
    assert "inside" in convert(one(state=[{"key": "p", "slots": [0.5, 2]}]))
    assert "inside" in convert(one(state=[{"key": "p", "slots": [0, 1e300]}]))
    assert "slots" in convert(one(state=[{"key": "p", "slots": [0, 1, 2]}]))
    assert "not a string" in convert(one(state=[{"key": "p", "slots": [0, 1], "mode": 3}]))
    assert "not an array" in convert(one(action=[{"key": "a", "slots": [0, 1], "mode": "q99",
                                                  "stats": {"q01": 0, "q99": [1]}}]))
    assert "no metadata for dataset" in convert(one(statistics="x_metadata.json"), {"y": {}})
    assert "JSON" in convert("{not json")
    assert "name" in convert(one(name="has space"))
    assert "twice" in convert({"embodiments": [one()["embodiments"][0]] * 2})
    assert "lo" in convert(one(action=[{"key": "a", "slots": [0, 1], "mode": "min_max",
                                        "stats": {"min": [2], "max": [1]}}]))
    assert "finite" in convert(one(action=[{"key": "a", "slots": [0, 1], "mode": "min_max",
                                            "stats": {"min": [0], "max": [1e300]}}]))


def test_rewriting_replaces_by_name_and_keeps_the_weights(files, tmp_path):
    _, path, _ = files
    spec = {"embodiments": [{"name": "auto", "state": [{"key": "p", "slots": [5, 6]}],
                             "action": [{"key": "a", "slots": [9, 10]}]},
                            {"name": "extra", "state": [{"key": "p", "slots": [0, 1]}],
                             "action": [{"key": "a", "slots": [0, 1]}]}]}
    (tmp_path / "re.json").write_text(json.dumps(spec))
    out = tmp_path / "re.gguf"
    subprocess.run([CONVERT, "--embodiment", str(tmp_path / "re.json"), str(path), str(out)],
                   check=True, capture_output=True)
    old, new = bh07.Model(str(path)), bh07.Model(str(out))
    names = [e.name for e in new.embodiments()]
    assert names == [e.name for e in old.embodiments()] + ["extra"]
    assert new.embodiments()[names.index("auto")].state_slots.tolist() == [5]
    # Same weights: the same chunk from both files.
    chunks = []
    for m in (old, new):
        s = m.session(n_threads=1)
        observe(s)
        chunks.append(s.sample(seed=4))
    np.testing.assert_array_equal(chunks[0], chunks[1])
