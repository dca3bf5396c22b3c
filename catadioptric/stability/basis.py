"""Map (f): basis design (m, δ): band coverage and the truncation of smooth patterns."""
from __future__ import annotations

import math

import numpy as np

from catadioptric.features.evaluation import cross_validated_accuracy
from catadioptric.simulator.optics.patterns import uniform_pattern

from .config import StabilityConfig


def band_coverage(basis, n: int = 20000) -> float:
    """Fraction of the band's solid angle inside at least one cap."""
    from catadioptric.simulator.optics.patterns import fibonacci_band
    th, ph = fibonacci_band(n, basis.theta_min, basis.theta_max)
    return float(np.mean(basis.membership(th, ph).any(-1)))

SMOOTH_PATTERNS = {
    "cos²θ": lambda th, ph: np.cos(th) ** 2,
    "cos θ": lambda th, ph: np.cos(th),
    "sin θ·cos φ (a tilt)": lambda th, ph: 1 + np.sin(th) * np.cos(ph),
    "1 + cos 2φ·sin²θ": lambda th, ph: 1 + np.cos(2 * ph) * np.sin(th) ** 2,
}

def truncation_error(basis, pattern, n: int = 20000) -> float:
    """Relative RMS (over solid angle) of the best approximation of a pattern by the caps
    (least squares over the band)."""
    from catadioptric.simulator.optics.patterns import fibonacci_band
    th, ph = fibonacci_band(n, basis.theta_min, basis.theta_max)
    A = basis.membership(th, ph).astype(float)
    L = pattern(th, ph)
    w, *_ = np.linalg.lstsq(A, L, rcond=None)
    return float(np.sqrt(np.mean((A @ w - L) ** 2) / np.mean(L ** 2)))

def map_basis(cfg_scene, sc: StabilityConfig, *, log=lambda *a: None) -> dict:
    """(f): per (m, δ), band coverage, truncation error of smooth patterns, accuracy of
    uniform, FDA, PCA (3), the first 4 forward-selected images, all basis images."""
    from catadioptric.pipeline.renderers import Renderers
    from catadioptric.pipeline.series import DemoSettings
    from catadioptric.pipeline.setup import build_setup
    from catadioptric.pipeline.accuracy import method_accuracies
    rows = []
    s = DemoSettings.from_scene(cfg_scene, seed=sc.seed, fda_shrinkage=sc.fda_shrinkage)
    U = None
    for m, delta in sc.basis_configs:
        cfg = cfg_scene.replace(where="stability map f", basis={"m": m, "delta_deg": delta},
                                camera={"resolution": sc.basis_resolution})
        st = build_setup(cfg)  # the scene's rung
        G = Renderers(st, s).series(sc.seed, sc.basis_spp).render_basis()
        X = G.reshape(m, -1).T[st.mask]
        y = st.y
        if U is None:
            U = Renderers(st, s).pattern(sc.seed, 16).render([uniform_pattern()])[0].ravel()[st.mask]
        cv = dict(n_splits=max(2, min(5, int(np.bincount(y).min()))), seed=sc.seed)
        acc = method_accuracies(X, y, U, shrinkage=sc.fda_shrinkage, **cv)
        acc["basis_all"] = cross_validated_accuracy(X, y, lambda A, b: (lambda Z: Z), **cv)
        b = st.basis
        rows.append({"m": m, "delta_deg": delta, "coverage": round(band_coverage(b), 4),
                     "overlapping": b.overlapping,
                     "truncation_error": {k: round(truncation_error(b, f), 4)
                                          for k, f in SMOOTH_PATTERNS.items()},
                     "accuracy": {k: round(v, 4) for k, v in acc.items()},
                     "se": round(math.sqrt(0.25 / y.size), 4)})
        log(f"  (f) m {m}, δ {delta:g}°: coverage {rows[-1]['coverage']:.2f}, FDA "
            f"{acc['fda']:.3f}, truncation(cos²θ) {rows[-1]['truncation_error']['cos²θ']:.3f}")
    best = max(r["accuracy"]["fda"] for r in rows)
    srt = sorted(rows, key=lambda r: r["coverage"])
    ok = [r for r in srt if r["accuracy"]["fda"] >= best - 0.01]
    return {"rows": rows, "smooth_patterns": list(SMOOTH_PATTERNS),
            "boundary": {"axis": "band coverage (fraction of the band's solid angle)",
                         "method": "FDA",
                         "value": ok[0]["coverage"] if ok else None,
                         "uncertainty": None, "at": {"m": ok[0]["m"], "delta_deg":
                                                     ok[0]["delta_deg"]} if ok else None,
                         "note": "the smallest coverage on the grid within 1 point of FDA's "
                                 "best accuracy"}}
