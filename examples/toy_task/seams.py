"""Seams at chunk boundaries: the asynchronous chunker (UAC, bh07.Chunker) against naive
synchronous chunking, with a trained toy policy in closed loop and a simulated inference latency.

Time runs in control ticks of PERIOD (20 ms, a 50 Hz robot); each world step is one tick. Every
inference takes a lognormal latency (median --latency-ms, sigma 0.3), seeded, the same draws for
both modes:
  naive    observe, infer, and meanwhile hold the last action (the robot waits); then execute the
           first --execute rows of the chunk, which were planned for the observation's tick.
  chunker  bh07.Chunker on a simulated clock: the ticks that fall inside a cycle are executed
           while it runs (the clock callback steps the world), the next committed actions are
           inpainted, the new chunk joins at its row for the current tick.
  stitch   the same without inpainting (prefix="stitch"): the committed prefix is kept and the new
           chunk's rows after it follow (for a model not trained with training-time RTC, as
           the official policy runs such checkpoints).
The seam metric: ||a_t - a_(t-1)|| (the 2-d velocity) where the executed action's content comes
from another chunk than the previous one's (inpainted rows belong to the chunk that made them),
against the same jump inside chunks; held ticks are left out of both.

  python3 seams.py MODEL.gguf [--episodes N] [--latency-ms L] [--execute K] [--seed S]
"""
import argparse
import math
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "..", "bindings", "python"))
import world as W  # noqa: E402

PERIOD_NS = 20_000_000


class Trace:
    """Executed actions with the chunk whose content each is; the seam metric over them."""

    def __init__(self):
        self.seam, self.inside, self.held = [], [], 0
        self.last, self.last_origin = None, None

    def add(self, action, origin, held=False):
        if held:
            self.held += 1
            return
        if self.last is not None:
            jump = float(np.linalg.norm(action - self.last))
            (self.seam if origin != self.last_origin else self.inside).append(jump)
        self.last, self.last_origin = action.copy(), origin


def push_window(session, info, seen, w, stride):
    for k in range(info.n_frames - 1, -1, -1):  # oldest first, as evaluate.py
        img = seen[max(0, len(seen) - 1 - k * stride)]
        for v in range(info.n_views):
            session.push_image(v, img)
    state = np.zeros(info.state_dim, np.float32)
    state[:2] = w.state()
    session.push_state(state)


def naive_episode(session, info, seed, latencies, execute, stride, trace):
    w = W.World(seed)
    session.reset()
    session.push_text(w.instruction)
    seen, last, n = [w.render()], np.zeros(2, np.float32), 0
    while not w.done:
        push_window(session, info, seen, w, stride)
        session.forward_latents()
        chunk = session.sample(seed=seed * 1000 + w.t)[:, :2]
        for _ in range(math.ceil(next(latencies) / PERIOD_NS)):  # the robot waits
            if w.done:
                break
            w.step(last)
            seen.append(w.render())
            trace.add(last, None, held=True)
        for r in range(min(execute, len(chunk))):
            if w.done:
                break
            last = chunk[r]
            w.step(last)
            seen.append(w.render())
            trace.add(last, n)
        n += 1
    return w.success


def chunker_episode(session, info, seed, latencies, stride, trace, prefix):
    import bh07
    w = W.World(seed)
    session.reset()
    session.push_text(w.instruction)
    seen = [w.render()]
    sim = {"now": 0, "next": 0, "calls": 0, "ticks": 0}  # ticks: pops so far (the C count)
    chunks, current = [], [None]  # telemetry; the chunk the robot executes

    def tick():
        sim["now"] = sim["next"]
        sim["next"] += PERIOD_NS
        if w.done:
            return
        tick_index = sim["ticks"]
        sim["ticks"] += 1
        try:
            action, flags = chunker.pop()
        except bh07.Error:  # before the first chunk: the robot waits
            w.step(np.zeros(2, np.float32))
            seen.append(w.render())
            trace.add(None, None, held=True)
            return
        a = action[:2]
        if flags & bh07.POP_NEW_CHUNK:
            current[0] = len(chunks) - 1
        c = chunks[current[0]]
        if flags & bh07.POP_HELD:
            trace.add(a, None, held=True)
        else:
            trace.add(a, c["origin"][tick_index - c["start_tick"]])
        w.step(a)
        seen.append(w.render())

    def clock():
        sim["calls"] += 1
        if sim["calls"] % 2:
            return sim["now"]
        end = sim["now"] + next(latencies)
        while sim["next"] <= end:
            tick()
        sim["now"] = end
        return end

    def on_chunk(t):
        origin = [len(chunks)] * info.chunk_len
        for j in range(t["prefix_len"]):
            p = chunks[-1]
            origin[j] = p["origin"][t["start_tick"] - p["start_tick"] + j]
        t["origin"] = origin
        chunks.append(t)

    chunker = bh07.Chunker(session, PERIOD_NS / 1e9, lambda s: push_window(s, info, seen, w, stride),
                           clock=clock, on_chunk=on_chunk, seed=seed * 1000, prefix=prefix)
    try:
        while not w.done:
            if not chunker.step():
                tick()
    finally:
        chunker.close()
    return w.success


def lognormal(rng, median_ms):
    while True:
        yield int(rng.lognormal(math.log(median_ms * 1e6), 0.3))


def run(model_path, episodes, latency_ms, execute, seed, stride=1):
    import bh07
    model = bh07.Model(model_path)
    info = model.info
    out = {}
    with model.session(n_threads=1) as s:
        for mode in ("naive", "chunker", "stitch"):
            trace, wins = Trace(), []
            for i in range(episodes):
                lat = lognormal(np.random.default_rng(seed + i), latency_ms)
                if mode == "naive":
                    wins.append(naive_episode(s, info, seed + i, lat, execute, stride, trace))
                else:
                    wins.append(chunker_episode(s, info, seed + i, lat, stride, trace,
                                                "inpaint" if mode == "chunker" else "stitch"))
            seam = np.array(trace.seam) if trace.seam else np.zeros(1)
            inside = np.array(trace.inside) if trace.inside else np.ones(1)
            out[mode] = dict(success=float(np.mean(wins)), seams=len(trace.seam),
                             seam_mean=float(seam.mean()), seam_max=float(seam.max()),
                             inside_mean=float(inside.mean()),
                             ratio=float(seam.mean() / inside.mean()),
                             held_per_episode=trace.held / episodes)
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("model")
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--latency-ms", type=float, default=60)
    ap.add_argument("--execute", type=int, default=4)
    ap.add_argument("--stride", type=int, default=1)
    ap.add_argument("--seed", type=int, default=10 ** 6)
    a = ap.parse_args()
    if a.episodes < 1 or a.execute < 1 or a.stride < 1 or not a.latency_ms > 0:
        ap.error("--episodes, --execute and --stride at least 1, --latency-ms above 0")
    res = run(a.model, a.episodes, a.latency_ms, a.execute, a.seed, a.stride)
    print(f"{a.episodes} episodes, latency lognormal median {a.latency_ms:g} ms (sigma 0.3) at "
          f"50 Hz; naive executes {a.execute} rows per chunk")
    print(f"{'mode':8s} {'success':>8s} {'seams':>6s} {'seam mean':>10s} {'seam max':>9s} "
          f"{'inside mean':>12s} {'seam/inside':>12s} {'held/episode':>13s}")
    for mode, r in res.items():
        print(f"{mode:8s} {100 * r['success']:7.1f}% {r['seams']:6d} {r['seam_mean']:10.4f} "
              f"{r['seam_max']:9.4f} {r['inside_mean']:12.4f} {r['ratio']:12.2f} "
              f"{r['held_per_episode']:13.2f}")


if __name__ == "__main__":
    main()
