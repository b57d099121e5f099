"""The runtime's counter-based normal stream (src/core/rng.h), element for element: element j of
seed's stream depends only on (seed, j), so the reference can take the runtime's MPG noise and
projection directions without replaying any state."""
import math

import numpy as np

M64 = (1 << 64) - 1


def mix64(z):
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & M64
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & M64
    return z ^ (z >> 31)


def normal_noise(seed, n, first=0):
    out = np.empty(n, dtype=np.float32)
    for i in range(n):
        j = first + i
        pair = j // 2
        h1 = mix64((seed + 0x9E3779B97F4A7C15 * (pair + 1)) & M64)
        h2 = mix64(h1 ^ 0xD1B54A32D192ED03)
        u1 = ((h1 >> 11) + 0.5) * 2.0 ** -53
        u2 = (h2 >> 11) * 2.0 ** -53
        r = math.sqrt(-2.0 * math.log(u1))
        a = 2.0 * math.pi * u2
        out[i] = r * math.cos(a) if j % 2 == 0 else r * math.sin(a)
    return out
