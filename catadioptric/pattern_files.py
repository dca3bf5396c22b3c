"""Patterns named on the command line: ``uniform``, ``basis:N``, weights files (``.npy``,
``.json`` from ``fit``, text), read and checked before anything renders (empty and
truncated files are bad input: one line naming the file)."""
from __future__ import annotations

import json
import math
import os

import numpy as np

from catadioptric.simulator.errors import InputError


def read_weights(spec: str) -> tuple[np.ndarray, dict]:
    """Weights over the basis from a file: ``.npy``, ``.json`` (an array of rows, or an
    object with ``weights`` as written by ``catadioptric fit``), or text (``.csv``: commas).
    Returns (k × m array, the JSON object's other keys)."""
    if not os.path.isfile(spec):
        raise InputError(f"--patterns: expected 'uniform', 'basis:N' or a weights file; "
                         f"no such file: {spec}")
    extra = {}
    try:
        if spec.endswith(".npy"):
            w = np.load(spec, allow_pickle=False)
        elif spec.endswith(".json"):
            with open(spec, encoding="utf-8") as f:
                obj = json.load(f)
            if isinstance(obj, dict):
                if "weights" not in obj:
                    raise InputError(f"--patterns: {spec} has no 'weights' key")
                extra = {k: v for k, v in obj.items() if k != "weights"}
                obj = obj["weights"]
            w = np.asarray(obj, dtype=float)
        else:
            import warnings
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # numpy warns on empty files
                w = np.loadtxt(spec, delimiter="," if spec.endswith(".csv") else None,
                               ndmin=2)
    except InputError:
        raise
    except (ValueError, TypeError, EOFError, OSError, UnicodeDecodeError) as e:
        # empty (EOFError), truncated or malformed files, and JSON whose 'weights' is not
        # a table of numbers (TypeError)
        raise InputError(f"--patterns: cannot read weights from {spec} "
                         f"({type(e).__name__}: {e})") from None
    try:
        w = np.atleast_2d(np.asarray(w, dtype=float))
    except (ValueError, TypeError) as e:
        raise InputError(f"--patterns: {spec} holds no table of numbers ({e})") from None
    names = extra.get("names")
    if names is not None and not (isinstance(names, list)
                                  and all(isinstance(n, str) and n for n in names)):
        raise InputError(f"--patterns: {spec}: 'names' must be a list of non-empty strings")
    if w.ndim != 2 or w.size == 0:
        raise InputError(f"--patterns: {spec} holds no k × m weights (shape {w.shape})")
    if not np.all(np.isfinite(w)):
        raise InputError(f"--patterns: {spec} holds non-finite weights")
    return w, extra


def parse_patterns(spec: str, basis):
    """``uniform``, ``basis:N`` or a weights file (k × m). Every row becomes emittable:
    a non-negative row is scaled into the projector range (peak 1, its scale kept), a signed
    row is split into a ± pair (eqs. 15–16).

    Returns (patterns, description for the metadata)."""
    from catadioptric.simulator.optics.patterns import Pattern, basis_series, split_pattern, uniform_pattern

    if spec == "uniform":
        return [uniform_pattern()], {"kind": "uniform"}
    if spec.startswith("basis:"):
        return basis_series(basis), {"kind": "basis", "basis": basis.to_dict()}
    w, extra = read_weights(spec)
    fitted = extra.get("basis")
    if isinstance(fitted, dict) and "theta_deg" in fitted:
        same = (len(fitted["theta_deg"]) == basis.m and np.allclose(
            np.radians(fitted["theta_deg"]), basis.theta, atol=1e-6) and np.allclose(
            np.radians(fitted["phi_deg"]), basis.phi, atol=1e-6))
        if not same:
            raise InputError(f"--patterns: {spec} was fitted on another basis (other device "
                             "or caps) than the scene's")
    if w.shape[1] != basis.m:
        raise InputError(f"--patterns: {spec} holds weights of shape {w.shape}; expected "
                         f"(k, m = {basis.m}) for the scene's basis")
    names = extra.get("names") or [f"w{i:03d}" for i in range(w.shape[0])]
    if len(names) != w.shape[0] or len(set(names)) != len(names):
        raise InputError(f"--patterns: {spec}: 'names' must be {w.shape[0]} unique names")
    patterns, rows = [], []
    for name, row in zip(names, w):
        if np.all(row >= 0):
            if not np.any(row > 0):
                raise InputError(f"--patterns: row {name!r} of {spec} is all zero")
            scale = basis.max_radiance(row)
            if not (math.isfinite(scale) and scale > 0):
                raise InputError(f"--patterns: row {name!r} of {spec} cannot be scaled into "
                                 "the projector range")
            patterns.append(Pattern(name, row / scale))
            rows.append({"name": name, "kind": "single", "scale": scale,
                         "parts": [name], "weights": row.tolist()})
        else:
            pair = split_pattern(row, basis, name=name)
            if not all(math.isfinite(v) for v in (pair.scale_pos, pair.scale_neg)):
                raise InputError(f"--patterns: row {name!r} of {spec} cannot be scaled")
            patterns += pair.patterns
            rows.append({"name": name, "kind": "pair", "scale_pos": pair.scale_pos,
                         "scale_neg": pair.scale_neg,
                         "parts": [p.name for p in pair.patterns], "weights": row.tolist()})
    info = {"kind": "weights", "file": os.path.abspath(spec), "rows": rows,
            "basis": basis.to_dict(), **{k: v for k, v in extra.items() if k != "names"}}
    return patterns, info


__all__ = ["read_weights", "parse_patterns"]
