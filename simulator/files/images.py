"""Grayscale images as a camera or a projector sees them: 8- and 16-bit PNG written
atomically (a temporary file, then a rename) and read back exactly (Pillow); PNG, TIFF
(8, 16 bit or float) and single-channel EXR read as levels with their full scale."""
from __future__ import annotations

import numpy as np

from ..errors import InputError
from .io import atomic_path


def write_png(path: str, levels: np.ndarray) -> None:
    """``levels`` (H, W), uint8 or uint16, as a grayscale PNG of that bit depth."""
    from PIL import Image
    a = np.ascontiguousarray(levels)
    if a.ndim != 2 or a.dtype not in (np.uint8, np.uint16):
        raise ValueError(f"a PNG of levels is (H, W) uint8 or uint16, got {a.shape} {a.dtype}")
    img = Image.fromarray(a)  # Pillow picks the mode from the dtype: L or I;16
    with atomic_path(path, suffix=".png") as tmp:
        img.save(tmp, format="PNG")


def _pil(path: str) -> tuple[np.ndarray, str]:
    """(the pixel array, Pillow's mode) of an image file, one-line errors."""
    from PIL import Image
    try:
        with Image.open(path) as img:
            return np.asarray(img), img.mode
    except (OSError, ValueError) as e:
        raise InputError(f"{path}: cannot read the image ({e})") from None


def read_png(path: str) -> np.ndarray:
    """A grayscale PNG's levels (H, W) as uint8 or uint16, as written."""
    a, mode = _pil(path)
    if mode == "L":
        return a.astype(np.uint8)
    if mode in ("I;16", "I;16B", "I"):
        return a.astype(np.uint16)
    raise InputError(f"{path}: a {mode} PNG, not grayscale of 8 or 16 bits")


def read_image(path: str) -> tuple[np.ndarray, float | None, str]:
    """A grayscale capture: (values (H, W) float64, full scale, kind). Integer images
    (8- or 16-bit PNG or TIFF) give their levels and full scale 2^bits − 1; float TIFF and
    EXR (one channel, or equal R, G, B) give their values and no full scale (nothing
    saturates at a known level)."""
    import os
    if not os.path.isfile(path):
        raise InputError(f"{path}: no such image")
    ext = os.path.splitext(path)[1].lower()
    if ext == ".exr":
        return _read_exr(path)
    if ext not in (".png", ".tif", ".tiff"):
        raise InputError(f"{path}: not a PNG, TIFF or EXR image")
    a, mode = _pil(path)
    if mode == "L":
        return a.astype(np.float64), 255.0, "8-bit"
    if mode in ("I;16", "I;16B", "I;16L"):
        return a.astype(np.float64), 65535.0, "16-bit"
    if mode == "F":
        return a.astype(np.float64), None, "float"
    raise InputError(f"{path}: a {mode} image; captures are grayscale, 8 or 16 bit or float")


def _read_exr(path: str):
    import OpenEXR
    try:
        with OpenEXR.File(path, separate_channels=True) as f:
            ch = {k: np.array(v.pixels, dtype=np.float64) for k, v in f.channels().items()}
    except Exception as e:  # OpenEXR raises plain RuntimeErrors for corrupt files
        raise InputError(f"{path}: cannot read as OpenEXR ({e})") from None
    if len(ch) == 1:
        return next(iter(ch.values())), None, "float"
    if set("RGB") <= set(ch) and np.array_equal(ch["R"], ch["G"]) and np.array_equal(
            ch["G"], ch["B"]):
        return ch["R"], None, "float"
    raise InputError(f"{path}: an EXR of channels {sorted(ch)}; a capture is one grayscale "
                     "channel")


__all__ = ["write_png", "read_png", "read_image"]
