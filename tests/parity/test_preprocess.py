"""The official image preprocessing, byte for byte against Pillow (python3-pil).

The official policy feeds PIL images through torchvision's Resize(S, BICUBIC, antialias=True),
CenterCrop(S), ToTensor and Normalize; on PIL images that is PIL's own bicubic resize to
(shorter = S, longer = int(S * long / short)) and a crop at round((new - S) / 2). The reference
(tests/reference/model.py) does exactly that with PIL; the runtime's shorter_bicubic_crop must give
the same floats, bit for bit, on photos of several sizes and aspect ratios, downscaled and
upscaled, with padded rows."""
import os
import subprocess
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "reference"))
from model import official_preprocess  # noqa: E402

TOOL = os.environ.get("BH07_PREPROCESS", "bh07_preprocess")
WORK = os.environ.get("BH07_WORKDIR", "/tmp/bh07_preprocess_test")


def photo(h, w, seed):
    """Smooth gradients, edges and noise: what a camera gives, not uniform noise."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:h, 0:w].astype(np.float32)
    img = np.stack([128 + 100 * np.sin(x / (7 + seed) + y / 13),
                    128 + 90 * np.cos(y / (5 + seed)) * (x > w / 3),
                    (x * 255 / max(w - 1, 1) + y * 3) % 256], axis=-1)
    img += rng.normal(0, 12, size=img.shape)
    return np.clip(img, 0, 255).astype(np.uint8)


SIZES = [(477, 720), (720, 477), (224, 224), (480, 640), (100, 100), (300, 50), (31, 1000),
         (19, 23), (224, 401), (1080, 1920), (225, 224), (2, 300)]


@pytest.mark.parametrize("h,w", SIZES)
@pytest.mark.parametrize("S", [224, 56])
def test_runtime_matches_pillow_bit_for_bit(h, w, S):
    os.makedirs(WORK, exist_ok=True)
    img = photo(h, w, seed=h + w)
    pad = 5
    padded = np.zeros((h, w * 3 + pad), np.uint8)  # rows with padding: a real stride
    padded[:, :w * 3] = img.reshape(h, w * 3)
    src, dst = os.path.join(WORK, f"in_{h}x{w}.u8"), os.path.join(WORK, f"out_{h}x{w}_{S}.f32")
    padded.tofile(src)
    subprocess.run([TOOL, src, str(w), str(h), str(w * 3 + pad), str(S), "shorter_bicubic_crop",
                    dst], check=True)
    got = np.fromfile(dst, np.float32).reshape(3, S, S)
    want = official_preprocess(img, S).numpy()
    diff = np.abs(got - want)
    assert diff.max() == 0, f"{h}x{w} -> {S}: {np.count_nonzero(diff)} values differ, max {diff.max()}"
