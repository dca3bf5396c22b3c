"""Methods compared at a photon budget: every method's captures as a *plan* — the k patterns
it projects (P: m × k over the basis, weights in [0, 1]) and how its features combine them
(M: k × l) — captured with the noise of :mod:`catadioptric.simulator.capture.budget` at an
equal total exposure, then classified by the paper's protocol.

Protocol (:func:`budget_accuracy`): stratified k-fold cross-validation; in each fold the
method's plan is fitted on the training pixels only (designs included); every pixel's
captures are drawn once with the capture model (each capture t = budget/k, the frames its
brightest pixel needs) of the patterns as the projector shows them (its bits, cap-level);
k-means (k = classes) on the training pixels' features, matched to
the labels on the training pixels (:class:`~.evaluation.KMeansClassifier`), and beside it a
linear classifier (what an inspection system would deploy); accuracy and per-class recall
pooled over the test folds.

Plans (:func:`plan`): ``uniform`` (one capture of uniform light, given as its own column
``u`` — it is not a sum of caps); ``fda`` (γ = 0.3, size-weighted), ``fda_balanced``,
``fda_noise`` (:class:`~.design.NoiseAwareFDA`) and ``pca``: l = k/2 discriminants or
components, each projected as a ± pair (parts scaled to the projector's full output, the
feature s⁺c⁺ − s⁻c⁻, eqs. 14–16); ``fs``: forward selection of k basis images;
``design`` (k non-negative patterns) and ``design_signed`` (k/2 ± pairs):
:class:`~.design.PatternDesign`.
"""
from __future__ import annotations

import numpy as np
from sklearn.model_selection import StratifiedKFold

from catadioptric.simulator.capture.budget import Sensor, capture
from catadioptric.simulator.capture.camera import ProjectorModel
from catadioptric.simulator.errors import InputError

from .design import NoiseAwareFDA, PatternDesign, pm_plan, shown
from .evaluation import KMeansClassifier, _linear_classifier
from .linear import FDA, PCA
from .selection import ForwardSelection

#: The projector of the budget studies (report, benchmark) and of ``design`` where no scene
#: gives one: 8 bits per pixel, linearised for an assumed γ 2.2 (stability's map (b)).
PROJECTOR = ProjectorModel(gamma=2.2, bits=8)

METHODS = ("uniform", "fda", "fda_balanced", "fda_noise", "pca", "fs", "design",
           "design_signed")


def plan(method: str, X, y, *, captures: int, sensor: Sensor, budget: float, r_ref: float,
         projector=None, seed: int = 0):
    """(P, M) of ``method`` fitted on (X, y) for ``captures`` captures (module docstring);
    ``uniform`` returns None (its one capture is the ``u`` column). The designs see the
    ``projector`` (their patterns are its levels); the other methods' patterns are what
    they ask for, which :func:`captured_features` shows through it."""
    k = captures
    c = np.unique(y).size
    cam = dict(full_well=sensor.full_well, read_noise=sensor.read_noise,
               adc_bits=sensor.adc_bits, budget=budget, r_ref=r_ref)
    if method == "uniform":
        return None
    if method in ("fda", "fda_balanced", "fda_noise", "pca", "design_signed") and k % 2:
        raise InputError(f"{method} projects ± pairs: captures must be even, got {k}")
    l = k // 2
    if method in ("fda", "fda_balanced", "fda_noise") and l > c - 1:
        l = c - 1  # no more discriminants than c − 1: the rest of the budget unused
    if method == "fda":
        return pm_plan(FDA(n_components=l, shrinkage=0.3).fit(X, y).loadings_)
    if method == "fda_balanced":
        return pm_plan(FDA(n_components=l, shrinkage=0.3, class_weight="balanced")
                       .fit(X, y).loadings_)
    if method == "fda_noise":
        return pm_plan(NoiseAwareFDA(n_components=l, **cam).fit(X, y).loadings_)
    if method == "pca":
        return pm_plan(PCA(n_components=l).fit(X).loadings_)
    if method == "fs":
        sel = ForwardSelection(n_features=k, random_state=seed).fit(X, y).selected_
        return np.eye(X.shape[1])[:, sel], np.eye(k)
    if method in ("design", "design_signed"):
        d = PatternDesign(captures=k, signed=method == "design_signed", seed=seed,
                          projector=projector, **cam).fit(X, y)
        return d.patterns_, d.combination_
    raise InputError(f"unknown method {method!r}: one of {', '.join(METHODS)}")


def captured_features(X, u, P, M, *, sensor: Sensor, budget: float, r_ref: float, rng,
                      projector=None):
    """The features of every row from one noisy capture of each pattern as the projector
    shows it (:func:`shown`), combined by M: (n, l). ``P`` None: one capture of ``u``
    (uniform light, every cap at full output: a level of any projector) with the whole
    budget."""
    if P is None:
        return capture(u, t=budget, sensor=sensor, r_ref=r_ref, rng=rng)[0][:, None]
    P = shown(P, projector)
    k = P.shape[1]
    C = np.stack([capture(X @ P[:, j], t=budget / k, sensor=sensor, r_ref=r_ref, rng=rng)[0]
                  if np.any(P[:, j]) else np.zeros(X.shape[0]) for j in range(k)], 1)
    return C @ M


def budget_accuracy(X, y, u, method: str, *, captures: int, sensor: Sensor, budget: float,
                    r_ref: float, projector=None, n_splits: int = 10, seed: int = 0) -> dict:
    """Cross-validated accuracy and per-class recall of ``method`` at the budget (module
    docstring), the patterns shown through ``projector`` (None: ideal): ``{"kmeans": acc,
    "linear": acc, "recall": {class: recall (k-means)}, "captures": images captured}``."""
    X = np.asarray(X, float)
    y = np.asarray(y)
    u = np.asarray(u, float)
    classes, counts = np.unique(y, return_counts=True)
    if counts.min() < n_splits:
        raise InputError(f"{n_splits}-fold cross-validation needs at least {n_splits} pixels "
                         f"in every class; the smallest has {counts.min()}")
    rng = np.random.default_rng(seed)
    pred = {"kmeans": np.empty_like(y), "linear": np.empty_like(y)}
    used = 1
    folds = StratifiedKFold(n_splits=n_splits, shuffle=True, random_state=seed)
    for train, test in folds.split(X, y):
        pl = plan(method, X[train], y[train], captures=captures, sensor=sensor,
                  budget=budget, r_ref=r_ref, projector=projector, seed=seed)
        P, M = pl if pl is not None else (None, None)
        used = 1 if P is None else P.shape[1]
        F = captured_features(X, u, P, M, sensor=sensor, budget=budget, r_ref=r_ref, rng=rng,
                              projector=projector)
        km = KMeansClassifier(classes.size, seed=seed).fit(F[train], y[train])
        pred["kmeans"][test] = km.predict(F[test])
        lin = _linear_classifier(seed).fit(F[train], y[train])
        pred["linear"][test] = lin.predict(F[test])
    return {"kmeans": float(np.mean(pred["kmeans"] == y)),
            "linear": float(np.mean(pred["linear"] == y)),
            "recall": {int(c): float(np.mean(pred["kmeans"][y == c] == c)) for c in classes},
            "captures": int(used)}


__all__ = ["METHODS", "PROJECTOR", "budget_accuracy", "captured_features", "plan", "pm_plan"]
