"""Per cap and class: a transport's class mean against a reference's, with a standard error
that rests on more than one degree of freedom (the benchmarks' and the tests' shared rule).

Each side is two renders of independent seeds, a and b (m, H, W). The class mean of their
mean, (a + b)/2, has the error of the class mean of d = (a − b)/2, pixel by pixel the same
variance and the same correlation between pixels. Half the difference of the two class means
is one draw of that error (one degree of freedom: with it, a 3-SE bound is exceeded by
chance in 20 % of the caps, P(|t₁| > 3)). Here the class's pixels are cut into tiles of
``tile`` × ``tile`` px and d's class mean is the weighted sum of the tiles' means D_t
(weights n_t / n), so

    SE² = c · Σ_t (n_t / n)² D_t²,

one degree of freedom per tile. Tiles are independent where the render's pixels are (the
camera-side renderers' pixels are); a render whose walk pass was averaged over a box of
(2r + 1)² px (:mod:`catadioptric.simulator.rendering.walk_filter`) correlates pixels across a
tile's border, which the factor c = 1 + 4 s / tile undoes for white noise (s = Σᵢ (i/w)(1 −
i/w) = (w² − 1)/(6w) over the box's width w = 2r + 1, the covariance a tile shares with each
of its four neighbours; an upper bound: only the walk's part of the noise is filtered).

A cap is *beyond* where |b| > max(floor, n SE) (n = 3 unless asked), b = mean(x)/mean(ref) − 1, SE the two
sides' in quadrature (relative to the reference's mean).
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


def class_caps(a, b, labels, k: int, *, tile: int = TILE, filter_px: int = 0):
    """Class k's mean per cap of (a + b)/2 (m,) and its SE (m,) from tiles, and the number
    of tiles (the SE's degrees of freedom). ``a``, ``b``: (m, H, W); ``labels``: (H, W)."""
    a = np.asarray(a, np.float64)
    b = np.asarray(b, np.float64)
    sel = labels == k
    n = int(sel.sum())
    if n == 0:
        raise ValueError(f"class {k}: no pixels")
    H, W = labels.shape
    rows, cols = np.nonzero(sel)
    t = (rows // tile) * ((W + tile - 1) // tile) + cols // tile
    tiles, inv = np.unique(t, return_inverse=True)
    d = 0.5 * (a[:, rows, cols] - b[:, rows, cols])  # (m, n)
    sums = np.zeros((a.shape[0], len(tiles)))
    np.add.at(sums.T, inv, d.T)  # per tile: Σ d = n_t D_t
    var = correlation_factor(filter_px, tile) * np.sum((sums / n) ** 2, axis=1)
    mean = 0.5 * (a[:, rows, cols] + b[:, rows, cols]).mean(1)
    return mean, np.sqrt(var), len(tiles)


def bias(x, ref, labels, classes, *, floor: float = 0.02, n_se: float = 3.0,
         tile: int = TILE, x_filter_px: int = 0, ref_filter_px: int = 0) -> dict:
    """Per class (of at least 20 pixels): the bias per cap of the pair ``x`` = (a, b)
    against the pair ``ref``, its SE, the caps beyond max(floor, n_se SE), the worst cap,
    and the degrees of freedom of each side's SE (its tiles)."""
    out = {}
    for k, name in enumerate(classes):
        if np.sum(labels == k) < 20:
            continue
        mx, sx, nx = class_caps(*x, labels, k, tile=tile, filter_px=x_filter_px)
        mr, sr, nr = class_caps(*ref, labels, k, tile=tile, filter_px=ref_filter_px)
        b = mx / mr - 1
        se = np.sqrt(sx ** 2 + (mx / mr) ** 2 * sr ** 2) / mr
        beyond = np.abs(b) > np.maximum(floor, n_se * se)
        j = int(np.argmax(np.abs(b)))
        out[name] = {"worst": round(float(b[j]), 5), "worst_cap": j,
                     "worst_se": round(float(se[j]), 5),
                     "caps_beyond": [int(i) for i in np.flatnonzero(beyond)],
                     "tiles": [nx, nr],
                     "bias": [round(float(v), 5) for v in b],
                     "se": [round(float(v), 5) for v in se]}
    return out
