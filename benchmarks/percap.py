"""Per cap and class: a transport's class mean against a reference's, with a standard error
that rests on more than one degree of freedom (the benchmarks' and the tests' shared rule).

Each side is N ≥ 2 renders of independent seeds (N, m, H, W). The class mean of one render
is the weighted sum of its tiles' means (tiles of ``tile`` × ``tile`` px, weights n_t / n);
tiles are independent where the render's pixels are (the camera-side renderers' pixels
are), so the variance of the class mean of the N renders' mean is

    SE² = c · Σ_t (n_t / n)² s_t² / N,

s_t² the sample variance over the N seeds of tile t's mean: (N − 1) degrees of freedom per
tile, (N − 1)·T in all (for N = 2, s_t² / 2 = D_t², D_t the tile's mean of (a − b)/2: the
rule of before). Seeds alone give N − 1 (with two, a 3-SE bound is exceeded by chance in
20 % of the caps, P(|t₁| > 3)); tiles alone would need the pixels' variance, which the
renders do not report. A render whose walk pass was averaged over a box of (2r + 1)² px
(:mod:`catadioptric.simulator.rendering.walk_filter`) correlates pixels across a tile's
border, which the factor c = 1 + 4 s / tile undoes for white noise (s = Σᵢ (i/w)(1 − i/w) =
(w² − 1)/(6w) over the box's width w = 2r + 1, the covariance a tile shares with each of its
four neighbours; an upper bound: only the walk's part of the noise is filtered).

A cap is *beyond* where |b| > max(floor, n SE) (n = 3 unless asked), b = mean(x)/mean(ref) −
1, SE the two sides' in quadrature (relative to the reference's mean). Per class, the caps
that an unbiased transport puts beyond by chance alone are expected to number
Σ_j P(|t_ν| > max(floor/SE_j, n)), ν the two sides' degrees of freedom by
Welch–Satterthwaite (``expected_beyond``): the count to hold the caps beyond against.
"""
from __future__ import annotations

import numpy as np

#: px: the tiles' side (≥ the widest walk-filter box the benchmarks use, 5 px)
TILE = 8


def correlation_factor(filter_px: int, tile: int = TILE) -> float:
    """c of the module docstring for a walk filter of radius ``filter_px`` [px] (1 for 0)."""
    if filter_px <= 0:
        return 1.0
    w = 2 * filter_px + 1
    return 1.0 + 4.0 * (w * w - 1) / (6.0 * w) / tile


def class_caps(renders, labels, k: int, *, tile: int = TILE, filter_px: int = 0):
    """Class k's mean per cap of the mean of ``renders`` (N ≥ 2 renders of independent
    seeds, each (m, H, W)) (m,), its SE (m,) from tiles and seeds, and the SE's degrees of
    freedom, (N − 1) × tiles. ``labels``: (H, W)."""
    x = np.asarray(renders, np.float64)
    if x.ndim != 4 or x.shape[0] < 2:
        raise ValueError(f"class_caps needs N ≥ 2 renders (N, m, H, W), got shape {x.shape}")
    sel = labels == k
    n = int(sel.sum())
    if n == 0:
        raise ValueError(f"class {k}: no pixels")
    H, W = labels.shape
    rows, cols = np.nonzero(sel)
    t = (rows // tile) * ((W + tile - 1) // tile) + cols // tile
    tiles, inv = np.unique(t, return_inverse=True)
    v = x[:, :, rows, cols]  # (N, m, n)
    sums = np.zeros((x.shape[0], x.shape[1], len(tiles)))
    np.add.at(np.moveaxis(sums, 2, 0), inv, np.moveaxis(v, 2, 0))  # per seed and tile: n_t·mean
    s2 = np.var(sums, axis=0, ddof=1)  # (m, T): over the seeds
    var = correlation_factor(filter_px, tile) * np.sum(s2 / n ** 2, axis=1) / x.shape[0]
    return v.mean(axis=(0, 2)), np.sqrt(var), (x.shape[0] - 1) * len(tiles)


def expected_beyond(se, dof_x: int, dof_r: int, se_x, se_r, *, floor: float = 0.02,
                    n_se: float = 3.0) -> float:
    """Caps an unbiased transport puts beyond max(floor, n_se SE) by chance (module
    docstring): relative SEs per cap ``se`` (the two sides' ``se_x``, ``se_r`` in
    quadrature) and each side's degrees of freedom."""
    from scipy.stats import t as student
    se, se_x, se_r = (np.asarray(a, np.float64) for a in (se, se_x, se_r))
    nu = (se_x ** 2 + se_r ** 2) ** 2 / (se_x ** 4 / dof_x + se_r ** 4 / dof_r)
    thr = np.maximum(floor / np.maximum(se, 1e-300), n_se)
    return float(np.sum(2 * student.sf(thr, nu)))


def bias(x, ref, labels, classes, *, floor: float = 0.02, n_se: float = 3.0,
         tile: int = TILE, x_filter_px: int = 0, ref_filter_px: int = 0) -> dict:
    """Per class (of at least 20 pixels): the bias per cap of the renders ``x`` (N ≥ 2
    seeds) against the renders ``ref`` (N' ≥ 2), its SE, the caps beyond max(floor, n_se
    SE), the caps expected beyond by chance, the worst cap, and the degrees of freedom of
    each side's SE."""
    out = {}
    for k, name in enumerate(classes):
        if np.sum(labels == k) < 20:
            continue
        mx, sx, nx = class_caps(x, labels, k, tile=tile, filter_px=x_filter_px)
        mr, sr, nr = class_caps(ref, labels, k, tile=tile, filter_px=ref_filter_px)
        b = mx / mr - 1
        se_x, se_r = sx / mr, (mx / mr) * sr / mr
        se = np.sqrt(se_x ** 2 + se_r ** 2)
        beyond = np.abs(b) > np.maximum(floor, n_se * se)
        j = int(np.argmax(np.abs(b)))
        out[name] = {"worst": round(float(b[j]), 5), "worst_cap": j,
                     "worst_se": round(float(se[j]), 5),
                     "caps_beyond": [int(i) for i in np.flatnonzero(beyond)],
                     "expected_beyond": round(expected_beyond(se, nx, nr, se_x, se_r,
                                                              floor=floor, n_se=n_se), 2),
                     "dof": [nx, nr],
                     "bias": [round(float(v), 5) for v in b],
                     "se": [round(float(v), 5) for v in se]}
    return out
