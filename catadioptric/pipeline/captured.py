"""Captured basis images in, a series out: what a real device's camera took under the m
basis patterns becomes a series file that ``fit``, ``design``, ``score``, ``inspect`` and
``stability`` read as they read a rendered one.

The corrections, each optional and recorded in the series' metadata, in this order:

1. the camera response: values v / full scale, then v^γ (γ = 1: a linear camera);
2. the dark frame (captured with the projector dark, same exposure) subtracted;
3. the flat field (a white reference, dark-subtracted) divided out, normalised to its mean
   over the image, so that the series keeps its scale;
4. each image divided by its exposure relative to the first one's: every image then reads
   as if taken at the first exposure;
5. saturated pixels (at the full scale in any image or the dark frame) left unscored
   (label −1), where asked; refused otherwise.

The result is relative radiance as the camera measured it: one global gain away from the
simulator's [W/(sr·m²)] relative (``compare`` fits it), and carrying the capture's own
noise, which a capture model does not add again.
"""
from __future__ import annotations

import csv
import glob
import hashlib
import os

import numpy as np

from catadioptric.simulator.errors import InputError
from catadioptric.simulator.files.images import read_image

IMAGE_EXTENSIONS = (".png", ".tif", ".tiff", ".exr")


def image_files(sources: list[str]) -> list[str]:
    """The capture files of ``sources`` (a folder, files, or quoted globs), in name order
    within each source."""
    files = []
    for s in sources:
        if os.path.isdir(s):
            found = sorted(os.path.join(s, f) for f in os.listdir(s)
                           if f.lower().endswith(IMAGE_EXTENSIONS))
            if not found:
                raise InputError(f"{s}: no PNG, TIFF or EXR image in the folder")
            files += found
        elif any(c in s for c in "*?["):
            found = sorted(glob.glob(s))
            if not found:
                raise InputError(f"{s}: no file matches")
            files += found
        else:
            files.append(s)
    return files


def read_manifest(path: str) -> list[dict]:
    """A CSV manifest: one row per capture with ``file`` (relative to the manifest's
    folder), ``cap`` (its basis pattern, 0 … m − 1) and ``exposure`` (any unit, the same
    for every row), in any order; returns the rows sorted by cap."""
    if not os.path.isfile(path):
        raise InputError(f"--manifest {path}: no such file")
    folder = os.path.dirname(os.path.abspath(path))
    with open(path, newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    if not rows or not {"file", "cap", "exposure"} <= set(rows[0]):
        raise InputError(f"--manifest {path}: a CSV with the columns file, cap, exposure")
    out = []
    for k, r in enumerate(rows, 2):
        try:
            cap = int(r["cap"])
            exposure = float(r["exposure"]) if (r["exposure"] or "").strip() else None
        except ValueError:
            raise InputError(f"--manifest {path}, line {k}: cap must be an integer and "
                             "exposure a number") from None
        if exposure is None:
            raise InputError(f"--manifest {path}, line {k}: {r['file']} has no exposure")
        if not (np.isfinite(exposure) and exposure > 0):
            raise InputError(f"--manifest {path}, line {k}: exposure must be > 0")
        out.append({"file": os.path.join(folder, r["file"]), "cap": cap,
                    "exposure": exposure})
    return sorted(out, key=lambda r: r["cap"])


def parse_classes(spec: str) -> dict[int, str]:
    """``0=substrate,1=silver,2=gold`` → {mask value: class name}."""
    table = {}
    for item in spec.split(","):
        value, sep, name = item.partition("=")
        try:
            v = int(value)
        except ValueError:
            v = None
        if not sep or v is None or v < 0 or not name.strip():
            raise InputError(f"--classes {spec}: expected VALUE=NAME pairs, e.g. "
                             "0=substrate,1=silver")
        if v in table or name.strip() in table.values():
            raise InputError(f"--classes {spec}: value {v} or name {name.strip()!r} twice")
        table[v] = name.strip()
    return table


def labels_from_mask(path: str, shape, table: dict[int, str], background: int | None):
    """(labels (H, W) int: class index by the table's order, −2 for ``background``; class
    names): every mask value must be in the table or the background."""
    mask, _, kind = read_image(path)
    if mask.shape != tuple(shape):
        raise InputError(f"--labels {path}: {mask.shape[1]}×{mask.shape[0]} px, the images "
                         f"are {shape[1]}×{shape[0]}")
    if kind == "float" and not np.array_equal(mask, np.round(mask)):
        raise InputError(f"--labels {path}: a mask holds integer class values")
    values = set(np.unique(mask).astype(int).tolist())
    unknown = values - set(table) - ({background} if background is not None else set())
    if unknown:
        raise InputError(f"--labels {path}: values {sorted(unknown)} are in the mask but not "
                         "in --classes (name them, or pass --background VALUE)")
    empty = [n for v, n in table.items() if v not in values]
    if empty:
        raise InputError(f"--classes: {', '.join(empty)} not in the mask {path}")
    order = sorted(table)
    labels = np.full(mask.shape, -2, np.int16)
    for k, v in enumerate(order):
        labels[mask == v] = k
    return labels, [table[v] for v in order]


def _sha256(path: str) -> str:
    with open(path, "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()


def _linear(values, full_scale, gamma: float):
    v = values / full_scale if full_scale else values
    return np.clip(v, 0.0, None) ** gamma if gamma != 1.0 else v


def import_series(entries: list[dict], *, m: int, gamma: float = 1.0, dark: str | None = None,
                  flat: str | None = None, mask_saturated: bool = False):
    """The captures ``entries`` ({file, cap, exposure or None}, one per basis pattern, in
    cap order) corrected as the module docstring says: (images (m, H, W) float32,
    unscored (H, W) bool — the saturated pixels —, the metadata of the import)."""
    if len(entries) != m:
        raise InputError(f"{len(entries)} capture(s) for a basis of m = {m} caps")
    caps = [e["cap"] for e in entries]
    if caps != list(range(m)):
        missing = sorted(set(range(m)) - set(caps))
        raise InputError(f"the captures' caps are not 0 … {m - 1}"
                         + (f" (missing: {missing[:10]})" if missing else ""))
    first, scale0, kind0 = read_image(entries[0]["file"])
    shape = first.shape
    images, saturated, files = [], np.zeros(shape, bool), []
    exposures = [e.get("exposure") for e in entries]
    if any(x is None for x in exposures) and not all(x is None for x in exposures):
        raise InputError("an exposure is missing for "
                         f"{entries[exposures.index(None)]['file']}")
    for e in entries:
        v, full, kind = read_image(e["file"])
        if v.shape != shape or kind != kind0:
            raise InputError(f"{e['file']}: {v.shape[1]}×{v.shape[0]} px, {kind}; the first "
                             f"capture is {shape[1]}×{shape[0]} px, {kind0}")
        if full is not None:
            saturated |= v >= full
        images.append(_linear(v, full, gamma))
        files.append({"file": os.path.abspath(e["file"]), "cap": e["cap"],
                      "exposure": e.get("exposure"), "sha256": _sha256(e["file"])})
    G = np.stack(images)
    corrections = {"response": "linear" if gamma == 1.0 else f"v^{gamma:g}",
                   "full_scale": scale0}
    for name, path in (("dark", dark), ("flat", flat)):
        if path is None:
            continue
        v, full, kind = read_image(path)
        if v.shape != shape:
            raise InputError(f"--{name} {path}: {v.shape[1]}×{v.shape[0]} px, the captures "
                             f"are {shape[1]}×{shape[0]}")
        if full is not None:
            saturated |= v >= full
        lin = _linear(v, full, gamma)
        if name == "dark":
            G = G - lin[None]
            dark_lin = lin
        else:
            ref = lin - dark_lin if dark is not None else lin
            if not np.all(ref > 0):
                raise InputError(f"--flat {path}: {int(np.sum(ref <= 0))} pixel(s) not above "
                                 "the dark frame; a flat field is lit everywhere")
            G = G / (ref / ref.mean())[None]
        corrections[name] = {"file": os.path.abspath(path), "sha256": _sha256(path)}
    if exposures[0] is not None:
        t = np.asarray(exposures, float)
        G = G / (t / t[0])[:, None, None]
        corrections["exposure"] = f"normalised to the first capture's exposure {t[0]:g}"
    n_sat = int(saturated.sum())
    if n_sat and not mask_saturated:
        raise InputError(f"{n_sat} pixel(s) saturated (at the full scale in a capture or the "
                         "dark frame): pass --mask-saturated to leave them unscored, or "
                         "capture again at a shorter exposure")
    corrections["saturated_pixels_unscored"] = n_sat
    return G.astype(np.float32), saturated, {"files": files, "corrections": corrections}


__all__ = ["IMAGE_EXTENSIONS", "image_files", "read_manifest", "parse_classes",
           "labels_from_mask", "import_series"]
