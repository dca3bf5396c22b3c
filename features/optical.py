"""Optical feature extraction: loadings → ± pattern pairs → rendered score images.

For a loading w_k the optical score image is ``s⁺·g(L⁺) − s⁻·g(L⁻)`` (eqs. 14–16, with
the scales of :func:`simulator.patterns.split_pattern`); it must equal the image-space score
``G·w_k`` (eq. 9) up to rendering noise.
"""
from __future__ import annotations

import numpy as np

from simulator.patterns import BasisPatterns, PatternPair, split_pattern


def pattern_pairs(loadings: np.ndarray, basis: BasisPatterns, *, prefix: str) -> list[PatternPair]:
    """One :class:`PatternPair` per column of W (m × l), named ``{prefix}{k}``."""
    w = np.asarray(loadings, dtype=float)
    if w.ndim != 2 or w.shape[0] != basis.m:
        raise ValueError(f"loadings must have shape (m = {basis.m}, l), got {w.shape}")
    return [split_pattern(w[:, k], basis, name=f"{prefix}{k + 1}") for k in range(w.shape[1])]


def optical_scores(pairs: list[PatternPair], renderer, progress=None) -> np.ndarray:
    """Render every part of every pair in one call; return score images (l, H, W)."""
    parts = [p for pair in pairs for p in pair.patterns]
    images = renderer.render(parts, progress=progress)
    by_name = {p.name: img for p, img in zip(parts, images)}
    return np.stack([pair.combine(by_name) for pair in pairs])


def relative_rms_difference(optical: np.ndarray, digital: np.ndarray, mask=None) -> float:
    """RMS(optical − digital) / std(digital) over the scored pixels (mask) — dimensionless."""
    o = np.asarray(optical, dtype=float)
    d = np.asarray(digital, dtype=float)
    if o.shape != d.shape:
        raise ValueError(f"shapes differ: {o.shape} vs {d.shape}")
    if mask is not None:
        o, d = o[mask], d[mask]
    sd = d.std()
    if sd == 0:
        raise ValueError("the image-space score is constant: relative difference undefined")
    return float(np.sqrt(np.mean((o - d) ** 2)) / sd)
