"""Optical feature extraction: loadings → ± pattern pairs → rendered score images.

For a loading w_k the optical score image is ``s⁺·g(L⁺) − s⁻·g(L⁻)`` (eqs. 14–16, with
the scales of :func:`catadioptric.simulator.optics.patterns.split_pattern`); it must equal the image-space score
``G·w_k`` (eq. 9) up to rendering noise.
"""
from __future__ import annotations

import numpy as np

from catadioptric.simulator.errors import InputError
from catadioptric.simulator.optics.patterns import BasisPatterns, PatternPair, split_pattern


def pattern_pairs(loadings: np.ndarray, basis: BasisPatterns, *, prefix: str) -> list[PatternPair]:
    """One :class:`PatternPair` per column of W (m × l), named ``{prefix}{k}``."""
    w = np.asarray(loadings, dtype=float)
    if w.ndim != 2 or w.shape[0] != basis.m:
        raise InputError(f"loadings must have shape (m = {basis.m}, l), got {w.shape}")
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
        raise InputError(f"shapes differ: {o.shape} vs {d.shape}")
    if mask is not None:
        o, d = o[mask], d[mask]
    sd = d.std()
    if sd == 0:
        raise InputError("the image-space score is constant: relative difference undefined")
    return float(np.sqrt(np.mean((o - d) ** 2)) / sd)


#: One-sided bound in standard errors of the mean excess (``optical_check``): a pass
#: needs the mean squared difference within Z_BOUND standard errors of the noise it should
#: have. Under agreement the excess is a mean over n pixels (CLT): P(fail) ≈ 3e-5 at 4.
Z_BOUND = 4.0


def optical_check(optical_a, optical_b, digital_a, digital_b, mask=None, *,
                  z: float = Z_BOUND) -> dict:
    """Optical against image-space scores with a bound derived from two renders of each.

    ``optical_a/b``: the optical score image from two independent renders (seeds); the
    estimate is their mean. ``digital_a/b``: G·w from two independent series. Per pixel i,
    with the means o_i, g_i and the two-render estimate of their noise variance
    v_i = ((a_i − b_i)²_opt + (a_i − b_i)²_dig)/4 (a quarter of the squared difference of
    two renders is the variance of their mean), agreement in expectation means
    E[(o_i − g_i)²] = E[v_i]: the check passes when the mean excess
    e = mean_i[(o_i − g_i)² − v_i] is at most ``z`` standard errors of that mean
    (std_i / √n: heavy-tailed Monte Carlo noise widens it by what the pixels themselves
    show, rather than by an assumed factor). Returns ``relative_rms`` (RMS(o − g) over the
    std of the image-space score), ``bound`` (the largest relative RMS that passes),
    ``noise_optical``, ``noise_digital`` (relative noise of the means), ``excess_z`` (e in
    standard errors) and ``passed``."""
    arrs = [np.asarray(a, dtype=float) for a in (optical_a, optical_b, digital_a, digital_b)]
    if mask is not None:
        arrs = [a[mask] for a in arrs]
    oa, ob, da, db = (a.ravel() for a in arrs)
    n = oa.size
    if n < 30:
        raise InputError(f"the optical check needs >= 30 scored pixels, got {n}")
    opt, dig = 0.5 * (oa + ob), 0.5 * (da + db)
    sd = dig.std()
    if sd == 0:
        raise InputError("the image-space score is constant: relative difference undefined")
    v_opt, v_dig = (oa - ob) ** 2 / 4, (da - db) ** 2 / 4
    d2 = (opt - dig) ** 2
    excess = d2 - v_opt - v_dig
    se = float(excess.std(ddof=1) / np.sqrt(n))
    rel = float(np.sqrt(d2.mean()) / sd)
    bound = float(np.sqrt(max(v_opt.mean() + v_dig.mean() + z * se, 0.0)) / sd)
    ez = float(excess.mean() / se) if se > 0 else 0.0
    return {"relative_rms": rel, "bound": bound,
            "noise_optical": float(np.sqrt(v_opt.mean()) / sd),
            "noise_digital": float(np.sqrt(v_dig.mean()) / sd), "excess_z": round(ez, 3),
            "passed": bool(rel <= bound)}
