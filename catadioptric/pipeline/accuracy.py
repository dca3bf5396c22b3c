"""Evaluation of the series and the features: cross-validated accuracy and recall per
class, segmentations, and the gap between the distant and the device rung."""
from __future__ import annotations

import numpy as np

from catadioptric.pipeline.optical_check import Patterns
from catadioptric.pipeline.renderers import Renderers
from catadioptric.pipeline.series import DemoSettings, Series
from catadioptric.pipeline.setup import Setup, build_setup


def image_counts(pairs) -> list[int]:
    """Captured images for the first l features, l = 1..len(pairs) (a ± pair counts two)."""
    return [int(v) for v in np.cumsum([p.n_images for p in pairs])]


def identity_accuracy(Z, y, *, cv: dict) -> float:
    """k-means accuracy on the images Z themselves (no feature fitted), by cross-validation."""
    from catadioptric.features.evaluation import cross_validated_accuracy
    return cross_validated_accuracy(Z, y, lambda A, b: (lambda Z: Z), **cv)


def fda_curve(X, y, fda_pairs, *, shrinkage: float, cv: dict) -> dict:
    """k-means accuracy on the first l FDA features, l = 1 … c − 1, FDA fitted on each
    training fold only; keyed by the images the l features' ± pairs capture."""
    from catadioptric.features import FDA
    from catadioptric.features.evaluation import cross_validated_curve
    levels = list(range(1, np.unique(y).size))
    curve = cross_validated_curve(
        X, y, lambda A, b: (lambda Z, l, f=FDA(shrinkage=shrinkage).fit(A, b):
                            f.transform(Z)[:, :l]), levels, **cv)
    return {str(n): curve[l] for l, n in zip(levels, image_counts(fda_pairs))}


def pca_curve(X, y, pca_pairs, levels, *, cv: dict) -> dict:
    """k-means accuracy on the first l PCA components for each l of ``levels``, PCA (as
    many components as ``pca_pairs``) fitted on each training fold only; keyed by the
    images the l components' ± pairs capture."""
    from catadioptric.features import PCA
    from catadioptric.features.evaluation import cross_validated_curve
    k = len(pca_pairs)
    curve = cross_validated_curve(
        X, y, lambda A, b: (lambda Z, l, p=PCA(n_components=k).fit(A):
                            p.transform(Z)[:, :l]), list(levels), **cv)
    counts = image_counts(pca_pairs)
    return {str(counts[l - 1]): curve[l] for l in levels}


def demo_accuracy(X, y, uniform_scored, patterns: Patterns, s: DemoSettings) -> dict:
    """k-means accuracy (k = classes) by cross-validation, patterns fitted on the training
    folds only; keys are numbers of captured images."""
    cv = dict(n_splits=s.n_splits, seed=s.seed)
    acc = {"uniform": {"1": identity_accuracy(uniform_scored[:, None], y, cv=cv)},
           "fda": fda_curve(X, y, patterns.fda_pairs, shrinkage=s.fda_shrinkage, cv=cv),
           "pca": pca_curve(X, y, patterns.pca_pairs,
                            range(1, len(patterns.pca_pairs) + 1), cv=cv),
           "basis_all": {str(X.shape[1]): identity_accuracy(X, y, cv=cv)}}
    return {k: {n: round(a, 4) for n, a in v.items()} for k, v in acc.items()}


def method_accuracies(X, y, uniform_scored, *, shrinkage: float, n_splits: int,
                      seed: int) -> dict:
    """Cross-validated k-means accuracy of uniform light, FDA (all c − 1 discriminants),
    PCA (3 components) and the first 4 forward-selected basis images: the short list the
    stability map (f) and the sweeps' ``accuracy_*`` objectives use."""
    from catadioptric.features import FDA, PCA
    from catadioptric.features.evaluation import cross_validated_accuracy
    from catadioptric.features.selection import ForwardSelection
    cv = dict(n_splits=n_splits, seed=seed)
    m = X.shape[1]
    return {
        "uniform": cross_validated_accuracy(uniform_scored[:, None], y,
                                            lambda A, b: (lambda Z: Z), **cv),
        "fda": cross_validated_accuracy(
            X, y, lambda A, b: FDA(shrinkage=shrinkage).fit(A, b).transform, **cv),
        "pca_3": cross_validated_accuracy(
            X, y, lambda A, b: PCA(n_components=min(3, m)).fit(A).transform, **cv),
        "fs_4": cross_validated_accuracy(
            X, y, lambda A, b: ForwardSelection(n_features=min(4, m), max_pixels=600).fit(
                A, b).transform, **cv)}


def demo_recall(X, y, uniform_scored, classes, s: DemoSettings) -> dict:
    """Per-class recall of uniform light, of FDA (all c − 1 discriminants) and of the
    class-balanced FDA (every class weighs the same, for small classes), by the same
    cross-validation as :func:`demo_accuracy`: {method: {class name: recall}}."""
    from catadioptric.features import FDA
    from catadioptric.features.evaluation import cross_validated_recall
    cv = dict(n_splits=s.n_splits, seed=s.seed)

    def fda(weight):
        return lambda A, b: FDA(shrinkage=s.fda_shrinkage, class_weight=weight).fit(
            A, b).transform
    r = {"uniform": cross_validated_recall(uniform_scored[:, None], y,
                                           lambda A, b: (lambda Z: Z), **cv),
         "fda": cross_validated_recall(X, y, fda("size"), **cv),
         "fda_balanced": cross_validated_recall(X, y, fda("balanced"), **cv)}
    return {m: {classes[k]: round(v, 4) for k, v in rec.items()} for m, rec in r.items()}


def fda_segmentation(setup: Setup, fda_scores, seed: int) -> np.ndarray:
    """Labels per pixel (H, W) from k-means (one cluster per class, matched to the classes)
    on the FDA score images ``fda_scores`` (l, H, W), fitted on the scored pixels; the
    background keeps -2 and mixed pixels :data:`MIXED`."""
    from catadioptric.features.evaluation import KMeansClassifier
    from catadioptric.simulator.rendering.scene import MIXED
    mask = setup.mask.reshape(setup.labels.shape)
    feats = np.stack([f[mask] for f in fda_scores], 1)
    clf = KMeansClassifier(len(setup.classes), seed=seed).fit(feats, setup.y)
    pred = np.where(setup.labels == -2, -2, MIXED).astype(np.int8)
    pred[mask] = clf.predict(feats)
    return pred


def gap_to_distant(setup: Setup, series: Series, patterns: Patterns, s: DemoSettings) -> dict:
    """The device-rung series against a distant-rung series of the same object and pixels:
    per basis image and overall (relative RMS over the scored pixels), the FDA/PCA scores
    of the device loadings on both, and FDA accuracy with all discriminants on each rung."""
    from catadioptric.features import FDA
    from catadioptric.features.evaluation import cross_validated_accuracy
    dist = build_setup(setup.cfg, rung="distant", obj=setup.obj)
    # a quarter of the series' samples: the distant rung's noise there (≈ 1–3 % per image)
    # is small against the gap it measures (≈ 0.2–0.5 relative RMS)
    spp = max(2, s.series_spp // 4)
    Gd = Renderers(dist, s).series(s.seed, spp).render_basis()
    m = setup.mask
    a, b = series.G[m], Series.matrix(Gd)[m]
    y = setup.y
    per = np.sqrt(np.mean((a - b) ** 2, 0) / np.mean(b ** 2, 0))
    ratio = a.mean(0) / b.mean(0)
    # per pixel and image: |device − distant| / distant, robust to the glints off F (a point
    # x ≠ F sees the hole's edge at smaller θ than θ_min, and smooth metal there can mirror
    # it into the camera: light that the distant rung never provides)
    rel = np.abs(a - b) / np.maximum(b, 1e-3 * b.mean())
    rings = np.unique(setup.basis.theta)
    out = {"distant_spp": spp,
           "series_relative_rms": float(np.sqrt(np.mean((a - b) ** 2) / np.mean(b ** 2))),
           "per_basis_relative_rms": {"median": float(np.median(per)), "max": float(per.max())},
           "per_basis_mean_ratio": {"min": float(ratio.min()), "max": float(ratio.max()),
                                    "by_theta_deg": {f"{np.degrees(t):.1f}": float(
                                        ratio[setup.basis.theta == t].mean()) for t in rings}},
           "per_pixel_relative_difference": {
               "median": float(np.median(rel)), "p90": float(np.percentile(rel, 90)),
               "p99": float(np.percentile(rel, 99)),
               "by_class_median": {n: float(np.median(rel[y == k])) for k, n in
                                   enumerate(setup.classes)}}}
    for name, est in (("fda", patterns.fda), ("pca", patterns.pca)):
        sa, sb = a @ est.loadings_, b @ est.loadings_
        out[f"{name}_scores_relative_rms"] = [
            float(np.sqrt(np.mean((sa[:, k] - sb[:, k]) ** 2)) / sb[:, k].std())
            for k in range(sa.shape[1])]
    n_img = image_counts(patterns.fda_pairs)[-1]
    acc = cross_validated_accuracy(
        b, y, lambda X, yy: FDA(shrinkage=s.fda_shrinkage).fit(X, yy).transform,
        n_splits=s.n_splits, seed=s.seed)
    out["accuracy_fda_all"] = {"images": n_img, "distant": round(acc, 4)}
    return out
