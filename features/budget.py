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

import math

import numpy as np
from sklearn.model_selection import StratifiedKFold

from catadioptric.simulator.capture.budget import Sensor, capture
from catadioptric.simulator.capture.camera import ProjectorModel
from catadioptric.simulator.errors import InputError

from .design import NoiseAwareFDA, PatternDesign, pm_plan, shown
from .evaluation import KMeansClassifier, _linear_classifier, with_recall_floor
from .linear import FDA, PCA
from .selection import ForwardSelection

#: The projector of the budget studies (report, benchmark) and of ``design`` where no scene
#: gives one: 8 bits per pixel, linearised for an assumed γ 2.2 (stability's map (b)).
PROJECTOR = ProjectorModel(gamma=2.2, bits=8)

METHODS = ("uniform", "fda", "fda_balanced", "fda_noise", "pca", "fs", "design",
           "design_signed")


def plan(method: str, X, y, *, captures: int, sensor: Sensor, budget: float, r_ref: float,
         projector=None, seed: int = 0, groups=None, design_options: dict | None = None):
    """(P, M) of ``method`` fitted on (X, y) for ``captures`` captures (module docstring);
    ``uniform`` returns None (its one capture is the ``u`` column). The designs see the
    ``projector`` (their patterns are its levels); the other methods' patterns are what
    they ask for, which :func:`captured_features` shows through it. ``groups`` (the
    instance of every row) and ``design_options`` (:class:`~.design.PatternDesign`'s
    ``instances``, ``objective``, ``instance_weight``, ``class_weight``): the designs'
    view of several instances; the other methods pool the rows."""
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
                          projector=projector, **cam, **(design_options or {})
                          ).fit(X, y, None if groups is None else np.asarray(groups))
        return d.patterns_, d.combination_
    raise InputError(f"unknown method {method!r}: one of {', '.join(METHODS)}")


def captured_features(X, u, P, M, *, sensor: Sensor, budget: float, r_ref: float, rng,
                      projector=None, relative: float = 0.0):
    """The features of every row from one noisy capture of each pattern as the projector
    shows it (:func:`shown`), combined by M: (n, l). ``P`` None: one capture of ``u``
    (uniform light, every cap at full output: a level of any projector) with the whole
    budget. ``relative`` [1]: an error of every capture that is not the camera's, Gaussian
    of standard deviation relative·c, independent per capture and pixel
    (:class:`~.design.CaptureNoise`'s ``relative``), drawn after the camera's."""
    if P is None:
        return _relative(capture(u, t=budget, sensor=sensor, r_ref=r_ref, rng=rng)[0],
                         relative, rng)[:, None]
    P = shown(P, projector)
    k = P.shape[1]
    C = np.stack([_relative(capture(X @ P[:, j], t=budget / k, sensor=sensor, r_ref=r_ref,
                                    rng=rng)[0], relative, rng)
                  if np.any(P[:, j]) else np.zeros(X.shape[0]) for j in range(k)], 1)
    return C @ M


def _relative(c, relative: float, rng):
    return c if not relative else c * (1.0 + relative * rng.standard_normal(c.shape))


def _classifiers(k: int, seed: int):
    """(name, unfitted classifier) of every classifier a budget evaluation reports:
    k-means (the paper's protocol), the linear classifier and the linear classifier with
    every class weighing the same."""
    return [("kmeans", KMeansClassifier(k, seed=seed)), ("linear", _linear_classifier(seed)),
            ("linear_balanced", _linear_classifier(seed, "balanced"))]


def budget_accuracy(X, y, u, method: str, *, captures: int, sensor: Sensor, budget: float,
                    r_ref: float, projector=None, n_splits: int = 10, seed: int = 0,
                    groups=None, design_options: dict | None = None,
                    relative: float = 0.0) -> dict:
    """Cross-validated accuracy and per-class recall of ``method`` at the budget (module
    docstring), the patterns shown through ``projector`` (None: ideal): ``{"kmeans": acc,
    "linear": acc, "linear_balanced": acc (every class weighing the same),
    "recall": {class: recall (k-means)}, "recall_linear": {…}, "recall_linear_balanced":
    {…}, "captures": images captured}``. ``groups``, ``design_options``: :func:`plan`'s (the
    folds split the pooled rows; each fold's design sees its training rows' instances).
    ``relative``: the captures' error that is not the camera's (:func:`captured_features`)."""
    X = np.asarray(X, float)
    y = np.asarray(y)
    u = np.asarray(u, float)
    classes, counts = np.unique(y, return_counts=True)
    if counts.min() < n_splits:
        raise InputError(f"{n_splits}-fold cross-validation needs at least {n_splits} pixels "
                         f"in every class; the smallest has {counts.min()}")
    rng = np.random.default_rng(seed)
    pred = {name: np.empty_like(y) for name, _ in _classifiers(classes.size, seed)}
    used = 1
    folds = StratifiedKFold(n_splits=n_splits, shuffle=True, random_state=seed)
    for train, test in folds.split(X, y):
        pl = plan(method, X[train], y[train], captures=captures, sensor=sensor,
                  budget=budget, r_ref=r_ref, projector=projector, seed=seed,
                  groups=None if groups is None else np.asarray(groups)[train],
                  design_options=design_options)
        P, M = pl if pl is not None else (None, None)
        used = 1 if P is None else P.shape[1]
        F = captured_features(X, u, P, M, sensor=sensor, budget=budget, r_ref=r_ref, rng=rng,
                              projector=projector, relative=relative)
        for name, clf in _classifiers(classes.size, seed):
            pred[name][test] = clf.fit(F[train], y[train]).predict(F[test])
    return {"kmeans": float(np.mean(pred["kmeans"] == y)),
            "linear": float(np.mean(pred["linear"] == y)),
            "recall": {int(c): float(np.mean(pred["kmeans"][y == c] == c)) for c in classes},
            "linear_balanced": float(np.mean(pred["linear_balanced"] == y)),
            "recall_linear": {int(c): float(np.mean(pred["linear"][y == c] == c))
                              for c in classes},
            "recall_linear_balanced": {int(c): float(np.mean(pred["linear_balanced"][y == c]
                                                             == c)) for c in classes},
            "captures": int(used)}


def holdout_accuracy(X, y, u, held, method: str, *, captures: int, sensor: Sensor,
                     budget: float, r_ref: float, projector=None, seed: int = 0,
                     groups=None, design_options: dict | None = None,
                     captured_held=None, relative: float = 0.0,
                     recall_floor: tuple | None = None) -> dict:
    """``method``'s accuracy on instances it never saw: the plan fitted on every row of
    (X, y) (its instances ``groups``), one noisy capture of every pattern of the training
    rows and of the held-out ones ``held`` = (X_h, y_h, u_h) at the budget, k-means and
    the linear classifier fitted on the training rows' features and applied to the
    held-out rows' (and the linear classifier with every class weighing the same,
    ``linear_balanced``). ``captured_held(P)`` (optional): the held-out rows' noiseless captures
    under the patterns P (m × k) as the projector shows them, from elsewhere — rendered
    through the device — instead of X_h·P. Returns the accuracies and per-class recalls of
    both classifiers with their binomial standard errors over the held-out pixels, and the
    plan (``patterns``, ``combination``); with ``captured_held``, also ``image_space``: the
    same plan and classifiers judged on X_h·P (another draw of the noise). ``relative``:
    the captures' error that is not the camera's (:func:`captured_features`; not added to
    rendered captures, which bring their own). ``recall_floor`` = (label, floor): also
    ``linear_floor``, the linear classifier with that class's logit raised until the
    training pixels' recall of it is at least the floor
    (:func:`~.evaluation.with_recall_floor`)."""
    X, y, u = np.asarray(X, float), np.asarray(y), np.asarray(u, float)
    Xh, yh, uh = (np.asarray(held[0], float), np.asarray(held[1]), np.asarray(held[2], float))
    if Xh.shape[1] != X.shape[1]:
        raise InputError(f"the held-out rows have {Xh.shape[1]} basis images, the "
                         f"training rows {X.shape[1]}")
    classes = np.unique(y)
    unknown = np.setdiff1d(np.unique(yh), classes)
    if unknown.size:
        raise InputError(f"the held-out rows have classes {unknown.tolist()} the training "
                         "rows do not")
    rng = np.random.default_rng(seed)
    pl = plan(method, X, y, captures=captures, sensor=sensor, budget=budget, r_ref=r_ref,
              projector=projector, seed=seed, groups=groups, design_options=design_options)
    P, M = pl if pl is not None else (None, None)
    kw = dict(sensor=sensor, budget=budget, r_ref=r_ref, rng=rng, projector=projector,
              relative=relative)
    F = captured_features(X, u, P, M, **kw)
    fitted = [(name, clf.fit(F, y)) for name, clf in _classifiers(classes.size, seed)]
    if recall_floor is not None:
        fitted.append(("linear_floor", with_recall_floor(
            _linear_classifier(seed).fit(F, y), F, y, *recall_floor)[0]))

    def judged(Fh):
        out = {"captures": 1 if P is None else int(P.shape[1]), "pixels": int(yh.size)}
        for name, clf in fitted:
            pred = clf.predict(Fh)
            a = float(np.mean(pred == yh))
            out[name] = {"accuracy": a, "se": math.sqrt(max(a * (1 - a), 0.0) / yh.size),
                         "recall": {int(c): float(np.mean(pred[yh == c] == c))
                                    for c in classes if np.any(yh == c)}}
        return out
    image_space = judged(captured_features(Xh, uh, P, M, **kw))
    if P is not None and captured_held is not None:
        C = np.asarray(captured_held(shown(P, projector)), float)
        if C.shape != (yh.size, P.shape[1]):
            raise InputError(f"the rendered held-out captures have shape {C.shape}, not "
                             f"{(yh.size, P.shape[1])}")
        out = judged(np.stack([capture(C[:, j], t=budget / P.shape[1], sensor=sensor,
                                       r_ref=r_ref, rng=rng)[0]
                               for j in range(P.shape[1])], 1) @ M)
        out["image_space"] = image_space
    else:
        out = image_space
    if P is not None:
        out["patterns"], out["combination"] = P, M
    return out


__all__ = ["METHODS", "PROJECTOR", "budget_accuracy", "captured_features", "holdout_accuracy",
           "plan", "pm_plan"]
