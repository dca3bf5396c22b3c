"""The scene every map but (c) and (f) reads, rendered once (two seeds), and the
statistics the maps share (hold-out k-means accuracy, mean ± SE, boundary crossings)."""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from catadioptric.features import FDA, PCA
from catadioptric.features.evaluation import KMeansClassifier
from catadioptric.features.optical import pattern_pairs
from catadioptric.simulator.optics.patterns import uniform_pattern

from .config import StabilityConfig


@dataclasses.dataclass
class Rendered:
    setup: object
    G: np.ndarray  # (n, m) clean series over the scored pixels (mean of two renders)
    G_noise: np.ndarray  # (n, m) per-pixel render noise (std of the mean)
    U: np.ndarray  # (n,) uniform image over the scored pixels
    y: np.ndarray
    train: np.ndarray  # bool (n,): the k-means training half
    pairs: list  # FDA then PCA ± pairs
    parts: dict  # part name → clean rendered image (n,)
    parts_noise: dict  # part name → per-pixel render noise (std of the mean)
    r_ref: float
    describe: dict


def render_scene(cfg_scene, sc: StabilityConfig, *, log=lambda *a: None) -> Rendered:
    """The scene's series (one pass, two seeds), uniform image and FDA/PCA ± part images
    (per pattern, two seeds) at the map resolution."""
    from catadioptric.pipeline.renderers import Renderers
    from catadioptric.pipeline.series import DemoSettings
    from catadioptric.pipeline.setup import build_setup
    cfg = cfg_scene.replace(where="stability", camera={"resolution": sc.resolution})
    setup = build_setup(cfg)  # the scene's rung (the command resolved auto)
    s = DemoSettings.from_scene(cfg_scene, series_spp=sc.series_spp,
                                optical_spp=sc.optical_spp, seed=sc.seed,
                                fda_shrinkage=sc.fda_shrinkage)
    rr = Renderers(setup, s)
    log(f"  rendering the series ({sc.resolution}² px, 2 × spp {s.series_spp // 2}) …")
    a, b = (r.render_basis() for r in rr.series_pair(s.series_spp))
    m = setup.mask
    Ga, Gb = (x.reshape(x.shape[0], -1).T[m] for x in (a, b))
    G = 0.5 * (Ga + Gb)
    y = setup.y
    U = rr.pattern(sc.seed, s.emitter_samples).render([uniform_pattern()])[0].ravel()[m]
    fda = FDA(shrinkage=s.fda_shrinkage).fit(G, y)
    pca = PCA(n_components=3).fit(G)
    pairs = (pattern_pairs(fda.loadings_, setup.basis, prefix="fda_")
             + pattern_pairs(pca.loadings_, setup.basis, prefix="pca_"))
    log(f"  rendering {sum(p.n_images for p in pairs)} ± pattern images (2 seeds) …")
    ra, rb = rr.pattern_pair(s.optical_spp, s.optical_emitter_samples)
    parts_all = [p for pair in pairs for p in pair.patterns]
    ia = ra.render(parts_all)
    ib = rb.render(parts_all)
    parts = {p.name: 0.5 * (x.ravel()[m] + z.ravel()[m]) for p, x, z in zip(parts_all, ia, ib)}
    parts_noise = {p.name: np.abs(x.ravel()[m] - z.ravel()[m]) / 2
                   for p, x, z in zip(parts_all, ia, ib)}
    rng = np.random.default_rng(sc.seed)
    train = np.zeros(y.size, bool)
    for k in np.unique(y):
        idx = np.flatnonzero(y == k)
        train[rng.choice(idx, idx.size // 2, replace=False)] = True
    r_ref = float(np.percentile(U, 99))
    return Rendered(setup, G, np.abs(Ga - Gb) / 2, U, y, train, pairs, parts, parts_noise,
                    r_ref, {"resolution": sc.resolution, "series_spp": s.series_spp,
                            "optical": ra.describe(), "pixels": int(y.size),
                            "classes": list(setup.classes)})


def holdout_accuracy(scores, y, train, *, seed=0, n_init=4) -> float:
    """k-means (k = classes) fitted and matched on the training half, scored on the rest."""
    s = np.asarray(scores, dtype=float).reshape(len(y), -1)
    clf = KMeansClassifier(np.unique(y).size, seed=seed, n_init=n_init).fit(s[train], y[train])
    return float(np.mean(clf.predict(s[~train]) == y[~train]))


def mean_se(values) -> tuple[float, float]:
    v = np.asarray(values, float)
    return float(v.mean()), float(v.std(ddof=1) / math.sqrt(v.size)) if v.size > 1 else 0.0


def crossing(xs, diff, diff_se, *, log_x=True):
    """Where ``diff(x)`` (with standard errors) changes sign: the interpolated x, with an
    uncertainty from where diff ± 1 SE crosses zero; None when it does not in the range."""
    xs, d, e = (np.asarray(v, float) for v in (xs, diff, diff_se))
    t = np.log(xs) if log_x else xs

    def cross(v):
        for i in range(len(v) - 1):
            if v[i] == 0:
                return t[i]
            if v[i] * v[i + 1] < 0:
                return t[i] + (t[i + 1] - t[i]) * v[i] / (v[i] - v[i + 1])
        return None
    c, lo, hi = cross(d), cross(d - e), cross(d + e)
    back = (np.exp if log_x else (lambda z: z))
    if c is None:
        return None
    ends = [back(v) for v in (lo, hi) if v is not None]
    return {"value": float(back(c)), "range": [float(min(ends + [back(c)])),
                                              float(max(ends + [back(c)]))]}
