"""The asynchronous chunker from Python: a simulated 50 Hz robot (deterministic: the clock runs the
ticks inside each cycle), the chunker's own thread with a Python observe, bad arguments, and
closing in every order."""
import gc
import os
import time

import numpy as np
import pytest

import bh07

MODEL = os.path.join(os.environ.get("BH07_TEST_MODELS", "."), "tiny.gguf")


@pytest.fixture
def session():
    m = bh07.Model(MODEL)
    s = m.session(n_threads=1)
    s.push_tokens([1, 2, 3])
    yield s
    s.close()
    m.close()


def push(s):
    for v in range(s.info.n_views):
        s.push_image(v, np.full((24, 24, 3), 100, np.uint8))
    s.push_state(np.zeros(s.info.state_dim, np.float32))


def test_simulated_robot_no_rewrite_no_underrun(session):
    period = 20_000_000
    sim = {"now": 0, "next": 0, "calls": 0, "popped": [], "chunks": []}
    rng = np.random.default_rng(0)
    chunker = None

    def tick():
        sim["now"] = sim["next"]
        sim["next"] += period
        try:
            sim["popped"].append(chunker.pop())
        except bh07.Error as e:
            assert e.status == bh07.STATE  # before the first chunk only
            assert not sim["chunks"]

    def clock():
        sim["calls"] += 1
        if sim["calls"] % 2:
            return sim["now"]
        end = sim["now"] + int(rng.lognormal(np.log(30e6), 0.25))
        while sim["next"] <= end:
            tick()
        sim["now"] = end
        return end

    chunker = bh07.Chunker(session, 0.02, push, clock=clock, num_steps=1,
                           on_chunk=sim["chunks"].append)
    while len(sim["popped"]) < 2000:
        if not chunker.step():
            tick()
    st = chunker.stats()
    assert st["rewrites"] == 0 and st["underruns"] == 0 and st["failed_cycles"] == 0
    assert st["ticks"] == 2000 + st["startup_pops"]
    assert st["chunks"] == len(sim["chunks"]) > 100
    for c in sim["chunks"]:
        assert c["rewrites"] == 0 and c["rows"].shape == (session.info.chunk_len, chunker.width)
    flags = [f for _, f in sim["popped"]]
    assert not any(f & bh07.POP_HELD for f in flags)
    assert sum(1 for f in flags if f & bh07.POP_NEW_CHUNK) > 100


def test_own_thread_with_a_python_observe(session):
    calls = []

    def observe(s):
        calls.append(1)
        push(s)

    with bh07.Chunker(session, 0.005, observe, num_steps=1) as c:
        c.start()
        got = 0
        deadline = time.time() + 10
        while got < 200 and time.time() < deadline:
            try:
                a, _ = c.pop()
                assert a.shape == (session.info.action_dim,) and np.isfinite(a).all()
                got += 1
            except bh07.Error as e:
                assert e.status == bh07.STATE and got == 0
            time.sleep(0.005)
        c.stop()
        assert got == 200 and len(calls) > 1 and c.stats()["failed_cycles"] == 0
        with pytest.raises(bh07.Error):  # start twice
            c.start()
            c.start()


def test_observe_exceptions_abandon_the_cycle(session):
    def broken(s):
        raise RuntimeError("camera unplugged")

    c = bh07.Chunker(session, 0.02, broken)
    with pytest.raises(bh07.Error):
        c.step()
    assert isinstance(c.last_exception, RuntimeError)
    st = c.stats()
    assert st["failed_cycles"] == 1 and st["last_failure"] == bh07.INVALID_ARGUMENT
    with pytest.raises(bh07.Error) as e:
        c.pop()
    assert e.value.status == bh07.STATE


def test_bad_arguments(session):
    with pytest.raises(TypeError):
        bh07.Chunker("not a session", 0.02, push)
    with pytest.raises(TypeError):
        bh07.Chunker(session, 0.02, "not callable")
    for period in (0, -1, float("nan"), float("inf"), True, "0.02", 60.5, 1e9):
        with pytest.raises((ValueError, TypeError)):
            bh07.Chunker(session, period, push)
    with pytest.raises(bh07.Error):
        bh07.Chunker(session, 0.02, push, max_delay=session.info.chunk_len)
    with pytest.raises(bh07.Error):
        bh07.Chunker(session, 0.02, push, refill_threshold=session.info.chunk_len)
    with pytest.raises(bh07.Error):
        bh07.Chunker(session, 0.02, push, latency_window=5000)
    with pytest.raises(ValueError):
        bh07.Chunker(session, 0.02, push, seed=-1)
    with pytest.raises(ValueError):
        bh07.Chunker(session, 0.02, push, seed=1 << 64)
    with pytest.raises(ValueError):
        bh07.Chunker(session, 0.02, push, prefix="sometimes")
    with pytest.raises(TypeError):
        bh07.Chunker(session, 0.02, push, num_steps=1.5)
    with pytest.raises(bh07.Error) as e:
        bh07.Chunker(session, 0.02, push, native=True)  # no embodiment set
    assert e.value.status == bh07.STATE
    c = bh07.Chunker(session, 0.02, push)
    c.close()
    with pytest.raises(ValueError):
        c.pop()
    c.close()  # twice


def test_closing_in_any_order():
    for order in range(3):
        m = bh07.Model(MODEL)
        s = m.session(n_threads=1)
        s.push_tokens([1])
        c = bh07.Chunker(s, 0.005, push, num_steps=1)
        c.start()
        time.sleep(0.05)
        if order == 0:  # the session first: it closes its chunker
            s.close()
            with pytest.raises(ValueError):
                c.pop()
            m.close()
        elif order == 1:  # the model first: the session keeps it alive
            m.close()
            c.close()
            s.close()
        else:  # everything dropped at once, the thread running
            del m, s, c
            gc.collect()
