"""Parity of the runtime against the PyTorch reference (tests/reference/).

For each preset: the reference writes a random checkpoint in the official layout (bf16, sharded),
bh07-convert turns it into GGUF (f32), the reference computes the golden scenario, and
bh07_parity replays it and compares ViT output, frame tokens, latents, one velocity and the
sampled actions (with and without a prefix).
Tolerances: tiny max abs error <= 1e-4; wide max abs error / max |ref| <= 1e-3.
*_vjepa: the paper's V-JEPA 2.1 vision encoder (tubelets of two frames, 3-D RoPE) in the window.
"""
import os
import subprocess
import sys

import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
REF = os.path.join(HERE, "..", "reference")

CASES = {"tiny": ("--abs", "1e-4"), "wide": ("--rel", "1e-3"),
         "tiny_official": ("--abs", "1e-4"), "wide_official": ("--rel", "1e-3"),
         "tiny_official_mpg": ("--abs", "1e-4"), "wide_official_mpg": ("--rel", "1e-3"),
         "tiny_vjepa": ("--abs", "1e-4"), "wide_vjepa": ("--rel", "1e-3")}


def run(cmd):
    print("+", " ".join(cmd), flush=True)
    res = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    print(res.stdout)
    assert res.returncode == 0, f"{cmd[0]} failed:\n{res.stdout}"
    return res.stdout


@pytest.mark.parametrize("preset", sorted(CASES))
def test_parity(preset):
    convert = os.environ.get("BH07_CONVERT")
    parity = os.environ.get("BH07_PARITY")
    if not convert or not parity:
        pytest.skip("BH07_CONVERT / BH07_PARITY not set (run through ctest)")
    work = os.path.join(os.environ.get("BH07_WORKDIR", "/tmp/bh07_parity"), preset)
    os.makedirs(work, exist_ok=True)
    ckpt, gguf, golden = (os.path.join(work, n) for n in ("ckpt", "model.gguf", "golden"))
    py = sys.executable
    run([py, os.path.join(REF, "make_checkpoint.py"), "--preset", preset, "--seed", "3",
         "--out", ckpt, "--shards", "2"])
    run([convert, ckpt, gguf, "--quiet"])
    run([py, os.path.join(REF, "golden.py"), "--checkpoint", ckpt, "--out", golden])
    mode, tol = CASES[preset]
    out = run([parity, gguf, golden, mode, tol, "--threads", "2"])
    assert "PASSED" in out
    if preset.startswith("wide"):  # keep the build tree small: these are regenerated on every run
        for p in (gguf,):
            os.remove(p)
