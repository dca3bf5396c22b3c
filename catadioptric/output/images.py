"""Grayscale PNG images of 8 or 16 bits per pixel, written atomically (a temporary file,
then a rename) and read back exactly (Pillow)."""
from __future__ import annotations

import numpy as np

from catadioptric.simulator.errors import InputError
from catadioptric.simulator.files.io import atomic_path


def write_png(path: str, levels: np.ndarray) -> None:
    """``levels`` (H, W), uint8 or uint16, as a grayscale PNG of that bit depth."""
    from PIL import Image
    a = np.ascontiguousarray(levels)
    if a.ndim != 2 or a.dtype not in (np.uint8, np.uint16):
        raise ValueError(f"a PNG of levels is (H, W) uint8 or uint16, got {a.shape} {a.dtype}")
    img = Image.fromarray(a)  # Pillow picks the mode from the dtype: L or I;16
    with atomic_path(path, suffix=".png") as tmp:
        img.save(tmp, format="PNG")


def read_png(path: str) -> np.ndarray:
    """A grayscale PNG's levels (H, W) as uint8 or uint16, as written."""
    from PIL import Image
    try:
        with Image.open(path) as img:
            mode = img.mode
            a = np.asarray(img)
    except (OSError, ValueError) as e:
        raise InputError(f"{path}: cannot read as PNG ({e})") from None
    if mode == "L":
        return a.astype(np.uint8)
    if mode in ("I;16", "I;16B", "I"):
        return a.astype(np.uint16)
    raise InputError(f"{path}: a {mode} PNG, not grayscale of 8 or 16 bits")


__all__ = ["write_png", "read_png"]
