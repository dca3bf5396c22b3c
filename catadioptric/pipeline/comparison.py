"""A captured series against the simulation of its scene: where the simulator and the
device agree, after one global gain, and where they do not.

Both are basis series over the same caps and pixels. The captured values are relative
radiance as the camera measured it, one unknown gain g from the simulator's (the camera's
sensitivity, the projector's power, the exposure); g is fitted once, by least squares over
every scored pixel and cap (g = ΣCS / ΣS²). Then per cap j and class c the ratio

    r_jc = mean_c(C_j) / (g · mean_c(S_j))

is 1 where the device does what the simulation says. Its standard error has two parts in
quadrature: the spread of the per-pixel ratios over the class's pixels over √n (a
capture's noise, independent from pixel to pixel), and, given two simulations of
independent seeds, half their difference of the class mean (the Monte Carlo noise, which
is correlated across pixels, so the spread does not see it; one degree of freedom). A cap
and class *disagree* where |r − 1| exceeds max(tolerance, 3 SE); a class of fewer than
:data:`MIN_PIXELS` pixels is reported but not judged (its SE rests on too few pixels).
The residual images (C − g·S) / (g · mean S) show where in the field.
"""
from __future__ import annotations

import numpy as np

from catadioptric.simulator.errors import InputError


#: the fewest pixels of a class whose caps are judged
MIN_PIXELS = 30


def comparison_files(folders) -> list[str]:
    """The ``compare.json`` of each folder ``catadioptric compare`` wrote (``report
    --compare``); a folder without one is a one-line error."""
    import os
    paths = []
    for folder in folders or ():
        path = os.path.join(folder, "compare.json")
        if not os.path.isfile(path):
            raise InputError(f"--compare {folder}: no compare.json (write it with "
                             "catadioptric compare --out FOLDER)")
        paths.append(path)
    return paths


def same_caps(a: dict, b: dict) -> bool:
    """Whether two recorded bases (``BasisPatterns.to_dict()``: ``theta_deg``, ``phi_deg``
    per cap) hold the same caps, in the same order (within 1e-6°)."""
    ta, tb = list(a.get("theta_deg") or []), list(b.get("theta_deg") or [])
    return (len(ta) == len(tb) and np.allclose(ta, tb, atol=1e-6)
            and np.allclose(a.get("phi_deg") or [], b.get("phi_deg") or [], atol=1e-6))


def check_comparable(cap_meta: dict, sim_meta: dict, C, S, *, captured: str, simulated: str):
    """Both basis series, over the same caps, of the same size."""
    for path, meta in ((captured, cap_meta), (simulated, sim_meta)):
        if (meta.get("patterns") or {}).get("kind") != "basis":
            raise InputError(f"{path}: not a basis series")
    a, b = cap_meta["patterns"]["basis"], sim_meta["patterns"]["basis"]
    if not same_caps(a, b):
        raise InputError(f"{simulated} is over other caps than {captured} (render it with "
                         f"--patterns basis:{len(a['theta_deg'])} and the captures' delta)")
    if C.shape != S.shape:
        raise InputError(f"{simulated} is {S.shape[2]}×{S.shape[1]} px, {captured} "
                         f"{C.shape[2]}×{C.shape[1]} (render it with --res {C.shape[2]})")


def global_gain(C, S, mask) -> float:
    """Least-squares g of C ≈ g·S over the scored pixels of every cap."""
    c, s = C[:, mask].astype(np.float64), S[:, mask].astype(np.float64)
    den = float(np.sum(s * s))
    if den <= 0:
        raise InputError("the simulated series is dark on every scored pixel")
    return float(np.sum(c * s) / den)


def compare_series(C, S, labels, classes, *, tolerance: float = 0.05, S2=None) -> dict:
    """The comparison of the module docstring: {gain, per class: per-cap ratio and SE,
    the caps that disagree}, and the residual images (m, H, W). ``S2``: a second
    simulation of another seed; the simulation is then the two's mean."""
    if not 0 < tolerance < 1:
        raise InputError(f"--tolerance must be in (0, 1), got {tolerance!r}")
    mask = labels >= 0
    S_a = S
    if S2 is not None:
        S = 0.5 * (S_a.astype(np.float64) + S2)
    g = global_gain(C, S, mask)
    per_class, disagree = {}, []
    for k, name in enumerate(classes):
        sel = labels == k
        n = int(sel.sum())
        if n < 2:
            continue
        c, s = C[:, sel].astype(np.float64), S[:, sel].astype(np.float64)
        ratio = c.mean(1) / (g * s.mean(1))
        with np.errstate(divide="ignore", invalid="ignore"):
            px = c / (g * s)
        px = np.where(np.isfinite(px), px, np.nan)
        se = np.nanstd(px, axis=1, ddof=1) / np.sqrt(np.sum(np.isfinite(px), 1))
        if S2 is not None:  # the mean of two: SE = half their difference
            mc = 0.5 * np.abs(S_a[:, sel].mean(1) - S2[:, sel].mean(1)) / s.mean(1)
            se = np.sqrt(se ** 2 + (ratio * mc) ** 2)
        bad = np.abs(ratio - 1) > np.maximum(tolerance, 3 * se)
        if n < MIN_PIXELS:
            bad[:] = False
        per_class[name] = {"pixels": n, "judged": n >= MIN_PIXELS, "ratio": [round(float(x), 5) for x in ratio],
                           "se": [round(float(x), 5) for x in se],
                           "worst_cap": int(np.argmax(np.abs(ratio - 1))),
                           "disagreeing_caps": [int(j) for j in np.flatnonzero(bad)]}
        disagree += [{"cap": int(j), "class": name, "ratio": round(float(ratio[j]), 4),
                      "se": round(float(se[j]), 4)} for j in np.flatnonzero(bad)]
    scale = g * np.maximum(S[:, mask].mean(1), 1e-30)[:, None, None]
    residual = ((C - g * S) / scale).astype(np.float32)
    residual[:, ~mask] = 0.0
    return {"gain": g, "tolerance": tolerance, "classes": per_class,
            "disagree": disagree,
            "rule": "|r − 1| > max(tolerance, 3 SE), r = mean(C) / (g · mean(S)) per cap and "
                    "class, g by least squares over every scored pixel and cap",
            "se_from": "pixel spread" + (" and two simulations" if S2 is not None else
                                         " only (one simulation: its Monte Carlo noise "
                                         "is not counted)")}, residual


__all__ = ["MIN_PIXELS", "comparison_files", "same_caps", "check_comparable", "global_gain", "compare_series"]
