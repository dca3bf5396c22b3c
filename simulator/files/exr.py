"""Illumination series as one multi-channel OpenEXR file (one float channel per pattern).

Layout: channel ``<pattern name>`` (FLOAT, radiance [W/(sr·m²)]) per pattern, channel
``label`` (FLOAT holding the integer material label, −1 = mixed) when labels are given, and the
metadata as JSON in the string header attribute ``catadioptric`` (device parameters, pattern
definitions, rung, spp, seed, package versions, channel order). Written atomically. The file
opens in ordinary OpenEXR tools (``exrheader``, ``exrinfo``, any EXR viewer).
"""
from __future__ import annotations

import json
import os

import numpy as np

from ..errors import InputError
from .io import _jsonable, atomic_path

META_KEY = "catadioptric"
LABEL_CHANNEL = "label"


class SeriesFileError(InputError):
    """A series file is missing, corrupt, truncated or inconsistent."""


def write_series(path, images: np.ndarray, names: list[str], *, labels=None,
                 metadata: dict | None = None) -> None:
    """Write (k, H, W) images as k channels named ``names`` (+ ``label``), atomically."""
    import OpenEXR

    images = np.asarray(images, dtype=np.float32)
    if images.ndim != 3 or images.shape[0] != len(names):
        raise InputError(f"images must be (k, H, W) with k = len(names) = {len(names)}, "
                         f"got {images.shape}")
    if len(set(names)) != len(names) or LABEL_CHANNEL in names:
        raise InputError("channel names must be unique and not 'label'")
    channels = {n: np.ascontiguousarray(img) for n, img in zip(names, images)}
    if labels is not None:
        labels = np.asarray(labels)
        if labels.shape != images.shape[1:]:
            raise InputError(f"labels must have shape {images.shape[1:]}, got {labels.shape}")
        channels[LABEL_CHANNEL] = labels.astype(np.float32)
    meta = dict(metadata or {})
    meta["channels"] = list(names)
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage,
              META_KEY: json.dumps(meta, default=_jsonable)}
    with atomic_path(path, suffix=".exr") as tmp:
        with OpenEXR.File(header, channels) as f:
            f.write(tmp)


def read_series(path):
    """Load a series: returns (images (k, H, W) float32, names, labels or None, metadata)."""
    import OpenEXR

    path = os.fspath(path)
    if not os.path.isfile(path):
        raise SeriesFileError(f"no such series file: {path}")
    try:
        with OpenEXR.File(path, separate_channels=True) as f:
            header = dict(f.header())
            channels = {k: np.array(v.pixels) for k, v in f.channels().items()}
    except Exception as e:  # OpenEXR raises plain RuntimeErrors for corrupt/truncated files
        raise SeriesFileError(f"cannot read {path} as OpenEXR ({e})") from None
    if META_KEY not in header:
        raise SeriesFileError(f"{path} is an EXR file but not a catadioptric series "
                              f"(no '{META_KEY}' header attribute)")
    try:
        meta = json.loads(header[META_KEY])
        names = list(meta["channels"])
    except (ValueError, KeyError, TypeError):
        raise SeriesFileError(f"{path}: corrupt '{META_KEY}' metadata") from None
    missing = [n for n in names if n not in channels]
    if missing:
        raise SeriesFileError(f"{path}: metadata lists {len(names)} pattern channels but "
                              f"{len(missing)} are missing (e.g. {missing[0]!r})")
    images = np.stack([channels[n].astype(np.float32) for n in names]) if names else None
    labels = channels.get(LABEL_CHANNEL)
    if labels is not None:
        labels = labels.astype(np.int8)
    return images, names, labels, meta


def series_matrix(path):
    """(G (n × m), labels (n,) or None, metadata) — G's columns are the channels (eq. 9)."""
    images, names, labels, meta = read_series(path)
    G = images.reshape(len(names), -1).T
    return G, (None if labels is None else labels.ravel()), meta
