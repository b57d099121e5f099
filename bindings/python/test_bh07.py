"""The Python binding against a tiny model (BH07_LIBRARY and BH07_TEST_MODELS set by ctest)."""
import os

import numpy as np
import pytest

import bh07

MODEL = os.path.join(os.environ.get("BH07_TEST_MODELS", "."), "tiny.gguf")


def observe(s, info, rng):
    s.push_tokens([3, 1, 4, 1, 5])
    for v in range(info.n_views):
        frame = rng.integers(0, 256, size=(48, 64, 3), dtype=np.uint8)
        s.push_image(v, frame[:, 5:60])  # a strided view: rows keep the parent's stride
    s.push_state(np.linspace(-1, 1, info.state_dim))
    s.forward_latents()


def test_control_step_and_determinism():
    m = bh07.Model(MODEL)
    assert m.info.chunk_len == 8 and m.info.action_dim == 200
    results = []
    for threads in (1, 2):
        s = m.session(n_threads=threads)
        observe(s, m.info, np.random.default_rng(0))
        a = s.sample(seed=5)
        assert a.shape == (8, 200) and np.isfinite(a).all()
        assert s.latents().shape == (m.info.n_latents, m.info.latent_dim)
        results.append(a)
        prefix = np.ones((2, 200), np.float32)
        assert np.array_equal(s.sample(seed=5, prefix=prefix)[:2], prefix)
        assert s.memory()["arena_bytes"] > 0
    assert np.array_equal(results[0], results[1])


def test_errors_raise_with_status_and_message():
    with pytest.raises(bh07.Error) as e:
        bh07.Model("/nonexistent.gguf")
    assert e.value.status == 2
    m = bh07.Model(MODEL)
    s = m.session(n_threads=1)
    with pytest.raises(bh07.Error) as e:
        s.sample()
    assert e.value.status == 7 and "forward" in str(e.value)
    with pytest.raises(bh07.Error) as e:
        s.push_state(np.full(m.info.state_dim, np.nan))
    assert e.value.status == 1
    observe(s, m.info, np.random.default_rng(1))
    assert np.isfinite(s.sample()).all()  # still usable
