"""Resumable rendering of an illumination series.

Each finished piece — one pattern's image (per-pattern rendering), or a block of rows of
all channels (one pass) — is saved atomically as ``<parts>/<key>.npy`` next to the output,
with ``<parts>/manifest.json`` holding a digest of the job (everything that changes the
rendered pixels; settings applied after rendering, such as the camera model, are not part of
it). Run the same job again after Ctrl-C or SIGKILL and finished pieces are loaded, not
re-rendered. Every renderer's samples are keyed by the global sample index and each
pattern's seed by its name, so the result is bit-identical to an uninterrupted run. The
parts folder is removed once the final file is written.
"""
from __future__ import annotations

import hashlib
import json
import os
import shutil

import numpy as np

from ..errors import InputError
from .io import atomic_path, remove_stale_temps, write_json


class ResumeMismatchError(InputError):
    """The parts folder belongs to a different job."""


def job_digest(job: dict) -> str:
    return hashlib.sha256(json.dumps(job, sort_keys=True, default=str).encode()).hexdigest()


class SeriesParts:
    """The on-disk store of finished pattern images of one job."""

    def __init__(self, folder: str, job: dict):
        from .. import __version__
        job = {**job, "catadioptric": __version__}  # parts of another version are not reused
        self.folder = folder
        self.digest = job_digest(job)
        manifest = os.path.join(folder, "manifest.json")
        if os.path.isdir(folder) and not os.path.exists(manifest) and not any(
                n.endswith(".npy") for n in os.listdir(folder)):
            write_json(manifest, {"digest": self.digest, "job": job})  # died before the manifest
        elif os.path.isdir(folder):
            try:
                with open(manifest) as f:
                    old = json.load(f).get("digest")
            except (OSError, ValueError):
                old = None
            if old != self.digest:
                raise ResumeMismatchError(
                    f"{folder} holds the partial results of a different job (other scene, "
                    f"patterns, resolution, spp or seed); rerun that job, or delete the folder")
        else:
            os.makedirs(folder)
            write_json(manifest, {"digest": self.digest, "job": job})
        remove_stale_temps(folder, folder=True)  # what a killed run was writing

    def count(self) -> int:
        """Finished pieces on disk."""
        try:
            return sum(n.endswith(".npy") and not n.startswith(".")
                       for n in os.listdir(self.folder))
        except OSError:
            return 0

    def _path(self, key) -> str:
        name = f"{key:05d}" if isinstance(key, int) else str(key)
        return os.path.join(self.folder, f"{name}.npy")

    def done(self, key) -> bool:
        return os.path.isfile(self._path(key))

    def load(self, key) -> np.ndarray:
        return np.load(self._path(key))

    def save(self, key, image: np.ndarray) -> None:
        with atomic_path(self._path(key), suffix=".npy") as tmp:
            with open(tmp, "wb") as f:
                np.save(f, np.asarray(image, dtype=np.float32))

    def remove(self) -> None:
        shutil.rmtree(self.folder, ignore_errors=True)


def render_resumable(renderer, patterns, parts: SeriesParts, progress=None) -> np.ndarray:
    """Images (k, H, W) of all patterns, rendering only those not yet in ``parts``."""
    n = renderer.scene.resolution
    out = np.empty((len(patterns), n, n), np.float32)
    for i, p in enumerate(patterns):
        if parts.done(i):
            out[i] = parts.load(i)
        else:
            out[i] = renderer.render_one(p)
            parts.save(i, out[i])
        if progress is not None:
            progress(1)
    return out
