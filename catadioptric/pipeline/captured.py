"""Captured basis images in, a series out: what a real device's camera took under the m
basis patterns becomes a series file that ``fit``, ``design``, ``score``, ``inspect`` and
``stability`` read as they read a rendered one.

The corrections, each optional and recorded in the series' metadata, in this order:

1. the camera response: values v / full scale, then v^γ (γ = 1: a linear camera);
2. the dark frame (captured with the projector dark, same exposure) subtracted;
3. the flat field (a white reference, dark-subtracted) divided out, normalised to its mean
   over the image, so that the series keeps its scale;
4. each image divided by its exposure × gain relative to the first one's: every image then
   reads as if taken at the first exposure and gain;
5. bracketed exposures of one cap (several manifest rows of the same cap) merged into one
   image: the weighted mean of their normalised values, each pixel weighted by the hat
   w(v) = min(v, 1 − v) of its level v in [0, 1] of the full scale (the weights of Debevec
   and Malik's merge with a linear response), a saturated pixel weighted 0; float images
   weigh 1 each;
6. saturated pixels (at the full scale in every exposure of a cap, or in the dark frame)
   left unscored (label −1), where asked; refused otherwise.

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
    """A manifest: CSV with the columns ``file`` (relative to the manifest's folder), ``cap``
    (its basis pattern, 0 … m − 1), ``exposure`` (any unit, the same for every row) and
    optionally ``gain``; or TOML, a ``[[capture]]`` table per row with the same keys. A cap
    on several rows is a bracket of exposures (merged). Returns the rows sorted by cap."""
    if not os.path.isfile(path):
        raise InputError(f"--manifest {path}: no such file")
    folder = os.path.dirname(os.path.abspath(path))
    if path.lower().endswith(".toml"):
        import tomllib
        try:
            with open(path, "rb") as f:
                rows = tomllib.load(f).get("capture")
        except tomllib.TOMLDecodeError as e:
            raise InputError(f"--manifest {path}: not valid TOML ({e})") from None
        if not isinstance(rows, list) or not rows:
            raise InputError(f"--manifest {path}: a [[capture]] table per capture, with "
                             "file, cap, exposure (and gain)")
        where = [f"[[capture]] {k + 1}" for k in range(len(rows))]
    else:
        with open(path, newline="", encoding="utf-8") as f:
            rows = list(csv.DictReader(f))
        if not rows or not {"file", "cap", "exposure"} <= set(rows[0]):
            raise InputError(f"--manifest {path}: a CSV with the columns file, cap, exposure "
                             "(and gain)")
        where = [f"line {k}" for k in range(2, len(rows) + 2)]
    out = []
    for r, at in zip(rows, where):
        if not isinstance(r, dict) or "file" not in r or "cap" not in r:
            raise InputError(f"--manifest {path}, {at}: file and cap are needed")
        try:
            cap = int(r["cap"])
            raw = r.get("exposure")
            exposure = float(raw) if str(raw if raw is not None else "").strip() else None
            raw = r.get("gain")
            gain = float(raw) if str(raw if raw is not None else "").strip() else 1.0
        except (TypeError, ValueError):
            raise InputError(f"--manifest {path}, {at}: cap must be an integer, exposure "
                             "and gain numbers") from None
        if exposure is None:
            raise InputError(f"--manifest {path}, {at}: {r['file']} has no exposure")
        if not (np.isfinite(exposure) and exposure > 0 and np.isfinite(gain) and gain > 0):
            raise InputError(f"--manifest {path}, {at}: exposure and gain must be > 0")
        out.append({"file": os.path.join(folder, str(r["file"])), "cap": cap,
                    "exposure": exposure, "gain": gain})
    return sorted(out, key=lambda r: (r["cap"], r["exposure"] * r["gain"]))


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


def _corrections_frame(path, name, shape, gamma):
    v, full, _ = read_image(path)
    if v.shape != shape:
        raise InputError(f"--{name} {path}: {v.shape[1]}×{v.shape[0]} px, the captures are "
                         f"{shape[1]}×{shape[0]}")
    return _linear(v, full, gamma), (v >= full if full is not None else np.zeros(shape, bool))


def import_series(entries: list[dict], *, m: int, gamma: float = 1.0, dark: str | None = None,
                  flat: str | None = None, mask_saturated: bool = False):
    """The captures ``entries`` ({file, cap, exposure or None, gain}; one per basis pattern,
    or several of one cap: a bracket) corrected and merged as the module docstring says:
    (images (m, H, W) float32, unscored (H, W) bool — the saturated pixels —, the
    metadata of the import)."""
    by_cap: dict[int, list[dict]] = {}
    for e in entries:
        by_cap.setdefault(e["cap"], []).append(e)
    if sorted(by_cap) != list(range(m)):
        missing = sorted(set(range(m)) - set(by_cap))
        extra = sorted(set(by_cap) - set(range(m)))
        raise InputError(f"{len(by_cap)} cap(s) captured for a basis of m = {m} caps"
                         + (f" (missing: {missing[:10]})" if missing else "")
                         + (f" (not in the basis: {extra[:10]})" if extra else ""))
    exposures = [e.get("exposure") for e in entries]
    if any(x is None for x in exposures) and not all(x is None for x in exposures):
        raise InputError("an exposure is missing for "
                         f"{entries[exposures.index(None)]['file']}")
    bracketed = any(len(v) > 1 for v in by_cap.values())
    if bracketed and exposures[0] is None:
        raise InputError("several captures of one cap (a bracket) need their exposures: "
                         "give them in a --manifest")
    read = {by_cap[0][0]["file"]: read_image(by_cap[0][0]["file"])}  # read once
    first, scale0, kind0 = read[by_cap[0][0]["file"]]
    shape = first.shape
    corrections = {"response": "linear" if gamma == 1.0 else f"v^{gamma:g}",
                   "full_scale": scale0}
    dark_lin = flat_map = None
    dark_sat = np.zeros(shape, bool)
    if dark is not None:
        dark_lin, dark_sat = _corrections_frame(dark, "dark", shape, gamma)
        corrections["dark"] = {"file": os.path.abspath(dark), "sha256": _sha256(dark)}
    if flat is not None:
        lin, sat = _corrections_frame(flat, "flat", shape, gamma)
        ref = lin - dark_lin if dark_lin is not None else lin
        if not np.all(ref > 0):
            raise InputError(f"--flat {flat}: {int(np.sum(ref <= 0))} pixel(s) not above the "
                             "dark frame; a flat field is lit everywhere")
        flat_map = ref / ref.mean()
        dark_sat = dark_sat | sat
        corrections["flat"] = {"file": os.path.abspath(flat), "sha256": _sha256(flat)}
    t0 = (by_cap[0][0]["exposure"] or 1.0) * by_cap[0][0].get("gain", 1.0)
    images, files = [], []
    saturated = dark_sat.copy()
    for cap in range(m):
        num = np.zeros(shape)
        den = np.zeros(shape)
        plain = np.zeros(shape)
        sat_all = np.ones(shape, bool)
        for e in by_cap[cap]:
            v, full, kind = read.pop(e["file"], None) or read_image(e["file"])
            if v.shape != shape or kind != kind0:
                raise InputError(f"{e['file']}: {v.shape[1]}×{v.shape[0]} px, {kind}; the "
                                 f"first capture is {shape[1]}×{shape[0]} px, {kind0}")
            x = _linear(v, full, gamma)
            if dark_lin is not None:
                x = x - dark_lin
            if flat_map is not None:
                x = x / flat_map
            rel = ((e["exposure"] or 1.0) * e.get("gain", 1.0)) / t0
            x = x / rel
            sat = v >= full if full is not None else np.zeros(shape, bool)
            sat_all &= sat
            if full is not None:
                level = v / full
                w = np.where(sat, 0.0, np.minimum(level, 1.0 - level))
            else:
                w = np.ones(shape)
            num += w * x
            den += w
            plain += x
            files.append({"file": os.path.abspath(e["file"]), "cap": cap,
                          "exposure": e.get("exposure"), "gain": e.get("gain", 1.0),
                          "sha256": _sha256(e["file"])})
        n = len(by_cap[cap])  # a bracket: hat-weighted; where no level has weight, the mean
        images.append(plain if n == 1 else np.where(den > 0, num / np.where(den > 0, den, 1.0),
                                                    plain / n))
        saturated |= sat_all
    G = np.stack(images)
    if exposures[0] is not None:
        corrections["exposure"] = (f"normalised to the first capture's exposure × gain "
                                   f"{t0:g}")
    if bracketed:
        corrections["hdr"] = ("brackets merged: mean of the normalised values weighted by "
                              "min(v, 1 − v) of each level v / full scale, saturated pixels "
                              "weighted 0")
    n_sat = int(saturated.sum())
    if n_sat and not mask_saturated:
        raise InputError(f"{n_sat} pixel(s) saturated (at the full scale in every capture "
                         "of a cap, or in the dark frame): pass --mask-saturated to leave "
                         "them unscored, or capture again at a shorter exposure")
    corrections["saturated_pixels_unscored"] = n_sat
    return G.astype(np.float32), saturated, {"files": files, "corrections": corrections}


def read_ramp(path: str, *, shape, dark: str | None = None, gamma: float = 1.0):
    """A ramp for the projector's γ (``calibrate --ramp``): a CSV with the columns ``file``
    (relative to the CSV's folder), ``level`` (the uniform pattern's requested radiance in
    (0, 1], shown as the projector images of the assumed γ show it) and optionally
    ``exposure``; each image read as :func:`import_series` reads a capture (camera
    response ``gamma``, the dark frame subtracted, normalised to the first row's
    exposure). Returns (levels, images (n, H, W) float64, the files' provenance)."""
    if not os.path.isfile(path):
        raise InputError(f"--ramp {path}: no such file")
    with open(path, newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    if not rows or not {"file", "level"} <= set(rows[0]):
        raise InputError(f"--ramp {path}: a CSV with the columns file, level (and exposure)")
    folder = os.path.dirname(os.path.abspath(path))
    dark_lin = _corrections_frame(dark, "dark", tuple(shape), gamma)[0] if dark else None
    levels, images, files, t0 = [], [], [], None
    for k, r in enumerate(rows, start=2):
        try:
            level = float(r["level"])
            t = float(r["exposure"]) if str(r.get("exposure") or "").strip() else 1.0
        except (TypeError, ValueError):
            raise InputError(f"--ramp {path}, line {k}: level and exposure must be "
                             "numbers") from None
        if not (0 < level <= 1) or not (np.isfinite(t) and t > 0):
            raise InputError(f"--ramp {path}, line {k}: level must be in (0, 1] and exposure "
                             "> 0")
        file = os.path.join(folder, str(r["file"]))
        if not os.path.isfile(file):
            raise InputError(f"--ramp {path}, line {k}: no such image {file}")
        v, full, _ = read_image(file)
        if v.shape != tuple(shape):
            raise InputError(f"{file}: {v.shape[1]}×{v.shape[0]} px; the captures are "
                             f"{shape[1]}×{shape[0]}")
        x = _linear(v, full, gamma)
        if dark_lin is not None:
            x = x - dark_lin
        t0 = t if t0 is None else t0
        levels.append(level)
        images.append(x / (t / t0))
        files.append({"file": os.path.abspath(file), "level": level, "exposure": t,
                      "sha256": _sha256(file)})
    return np.array(levels), np.stack(images).astype(np.float64), files


__all__ = ["IMAGE_EXTENSIONS", "image_files", "read_manifest", "parse_classes",
           "labels_from_mask", "import_series", "read_ramp"]
