"""Unsupervised material classification of score images and its cross-validation.

Protocol (section 4 of the paper, made leak-free):
- Pixels labelled MIXED (straddling two materials) are left out; the rest are split into
  ``n_splits`` = 10 stratified folds (shuffled with ``seed``).
- In each fold, the feature extractor (FDA, PCA, …) is fitted on the training pixels only, so
  no test pixel enters a pattern; k-means (k = number of classes, ``n_init`` restarts) is fitted
  on the training pixels' scores; clusters are matched to labels by the Hungarian algorithm on
  the training confusion matrix; test pixels are assigned to the nearest centre and scored.
- Accuracy is the fraction of test pixels classified correctly, pooled over the folds.

Beside k-means, ``classifier="linear"`` fits a supervised linear classifier on the training
folds' scores (multinomial logistic regression on standardised scores): what an inspection
system that knows its classes would deploy on the captured features.
"""
from __future__ import annotations

import contextlib
from typing import Callable

import numpy as np
from scipy.optimize import linear_sum_assignment
from sklearn.cluster import KMeans
from sklearn.model_selection import StratifiedKFold

from catadioptric.simulator.errors import InputError


#: Below this many pixels, cross-validation runs its k-means (and the features' BLAS) on one
#: thread: the problems are small, and the threads' overhead made the report's
#: cross-validation slower on 2 cores, at the same accuracies to every digit
#: (docs/benchmarks.md, "Measurements behind the code's defaults").
ONE_THREAD_BELOW = 50_000


def _threads_for(n_pixels: int):
    """One thread for OpenMP/BLAS while a small cross-validation runs (scikit-learn's own
    dependency threadpoolctl), else no change."""
    if n_pixels >= ONE_THREAD_BELOW:
        return contextlib.nullcontext()
    from threadpoolctl import threadpool_limits
    return threadpool_limits(1)


#: From this many pixels on, the folds of a small cross-validation (below
#: :data:`ONE_THREAD_BELOW`, one thread each) run in parallel processes, one per core
#: (joblib's loky, scikit-learn's own dependency; ``LOKY_MAX_CPU_COUNT`` caps the cores).
#: Below it a process's start costs more than a fold.
PARALLEL_FROM = 2_000


def _fold_jobs(n_pixels: int, n_folds: int) -> int:
    if not PARALLEL_FROM <= n_pixels < ONE_THREAD_BELOW:
        return 1
    from joblib import cpu_count
    return max(1, min(n_folds, cpu_count()))


def _map_folds(fold, X, y, folds) -> list:
    """``fold(X, y, train, test)`` for every (train, test) of ``folds``, in order: in one
    process or in parallel ones (:data:`PARALLEL_FROM`); each fold is computed the same
    way in both (its own fits, one BLAS thread), so the results are the same."""
    splits = list(folds.split(X, y))
    jobs = _fold_jobs(X.shape[0], len(splits))
    if jobs == 1:
        return [_one_thread_fold(fold, X, y, train, test) for train, test in splits]
    from joblib import Parallel, delayed
    return Parallel(n_jobs=jobs, backend="loky")(
        delayed(_one_thread_fold)(fold, X, y, train, test) for train, test in splits)


def _one_thread_fold(fold, X, y, train, test):
    with _threads_for(X.shape[0]):
        return fold(X, y, train, test)


def match_clusters(clusters: np.ndarray, labels: np.ndarray, k: int) -> np.ndarray:
    """Map cluster index → label maximising agreement (Hungarian); returns an array (k,)."""
    conf = np.zeros((k, max(k, int(labels.max()) + 1)), dtype=np.int64)
    np.add.at(conf, (clusters, labels), 1)
    rows, cols = linear_sum_assignment(-conf)
    mapping = np.zeros(k, dtype=np.int64)
    mapping[rows] = cols
    return mapping


class KMeansClassifier:
    """k-means on score vectors with Hungarian matching of clusters to labels."""

    def __init__(self, k: int, *, seed: int = 0, n_init: int = 4):
        self.k = k
        self.seed = seed
        self.n_init = n_init

    def fit(self, scores: np.ndarray, labels: np.ndarray) -> "KMeansClassifier":
        s = np.asarray(scores, dtype=float).reshape(len(labels), -1)
        # labels of any values: work on their codes 0..c-1, map back in predict
        self.classes_, codes = np.unique(labels, return_inverse=True)
        k = max(self.k, self.classes_.size)
        self.km_ = KMeans(self.k, n_init=self.n_init, random_state=self.seed).fit(s)
        self.mapping_ = match_clusters(self.km_.labels_, codes, k)[: self.k]
        return self

    def predict(self, scores: np.ndarray) -> np.ndarray:
        s = np.asarray(scores, dtype=float).reshape(scores.shape[0], -1)
        codes = self.mapping_[self.km_.predict(s)]
        out = np.full(codes.shape, -1, dtype=self.classes_.dtype)  # -1: a cluster no class got
        known = codes < self.classes_.size
        out[known] = self.classes_[codes[known]]
        return out


CLASSIFIERS = ("kmeans", "linear")


def _linear_classifier(seed: int, class_weight: str | None = None):
    """Multinomial logistic regression on standardised features; ``class_weight``
    ``"balanced"``: every class weighs the same (a rare defect is not traded for the good
    part's pixels)."""
    from sklearn.linear_model import LogisticRegression
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler
    return make_pipeline(StandardScaler(), LogisticRegression(
        max_iter=2000, random_state=seed, class_weight=class_weight))


def with_recall_floor(clf, F, y, label, floor: float):
    """The fitted linear classifier ``clf`` (:func:`_linear_classifier`) with the logit of
    class ``label`` raised just enough that at least ``floor`` of that class's rows of F are
    assigned to it — a Neyman–Pearson operating point: the class's miss rate bounded on the
    training pixels, paid for in false alarms on the others (never lowered: a floor already
    met leaves the classifier as it is). Returns (clf, the shift of the logit)."""
    if not 0 < floor < 1:
        raise InputError(f"a recall floor must lie in (0, 1), got {floor!r}")
    y = np.asarray(y)
    scaler, logreg = clf.steps[0][1], clf.steps[1][1]
    classes = list(logreg.classes_)
    if label not in classes:
        raise InputError(f"the recall floor's class {label!r} is not among {classes}")
    c = classes.index(label)
    rows = np.asarray(F, float)[y == label]
    if rows.shape[0] == 0:
        raise InputError(f"no training pixels of class {label!r} for its recall floor")
    d = logreg.decision_function(scaler.transform(rows))
    if d.ndim == 1:  # two classes: one logit, of classes[1] against classes[0]
        d = np.stack([np.zeros_like(d), d], 1)
    margin = np.max(np.delete(d, c, axis=1), axis=1) - d[:, c]
    shift = max(0.0, float(np.quantile(margin, floor, method="higher")) + 1e-9)
    if logreg.intercept_.size == 1:
        logreg.intercept_ = logreg.intercept_ + (shift if c == 1 else -shift)
    else:
        logreg.intercept_ = logreg.intercept_.copy()
        logreg.intercept_[c] += shift
    return clf, shift


def cross_validated_predictions(X: np.ndarray, y: np.ndarray,
                                features: Callable[[np.ndarray, np.ndarray], Callable],
                                *, n_splits: int = 10, seed: int = 0,
                                classifier: str = "kmeans") -> np.ndarray:
    """Every pixel's label predicted while it was in the test fold (stratified k-fold CV,
    features and classifier fitted on the training folds only): k-means matched to the
    labels (the paper's protocol), or ``"linear"`` (module docstring)."""
    X = np.asarray(X, dtype=float)
    y = np.asarray(y)
    if X.shape[0] != y.shape[0]:
        raise InputError("X and y must have the same number of rows")
    if classifier not in CLASSIFIERS:
        raise InputError(f"classifier must be one of {CLASSIFIERS}, got {classifier!r}")
    k = np.unique(y).size
    pred = np.empty_like(y)
    folds = StratifiedKFold(n_splits=n_splits, shuffle=True, random_state=seed)

    def fold(X, y, train, test):
        transform = features(X[train], y[train])
        clf = (KMeansClassifier(k, seed=seed) if classifier == "kmeans"
               else _linear_classifier(seed))
        clf.fit(transform(X[train]), y[train])
        return clf.predict(transform(X[test]))
    for (_, test), p in zip(folds.split(X, y), _map_folds(fold, X, y, folds)):
        pred[test] = p
    return pred


def cross_validated_accuracy(X: np.ndarray, y: np.ndarray,
                             features: Callable[[np.ndarray, np.ndarray], Callable],
                             *, n_splits: int = 10, seed: int = 0,
                             classifier: str = "kmeans") -> float:
    """Pooled test accuracy of k-means on features, by stratified k-fold CV (module docstring).

    ``features(X_train, y_train)`` returns a function mapping pixel rows of X to score vectors
    (fitted on the training fold only).
    """
    pred = cross_validated_predictions(X, y, features, n_splits=n_splits, seed=seed,
                                       classifier=classifier)
    return int(np.sum(pred == np.asarray(y))) / len(pred)


def cross_validated_recall(X: np.ndarray, y: np.ndarray, features: Callable,
                           *, n_splits: int = 10, seed: int = 0,
                           classifier: str = "kmeans") -> dict:
    """Per-class recall {label: share of the class's pixels predicted as it} of the same
    pooled CV predictions (what pixel accuracy hides when one class dominates)."""
    y = np.asarray(y)
    pred = cross_validated_predictions(X, y, features, n_splits=n_splits, seed=seed,
                                       classifier=classifier)
    return {int(c): float(np.mean(pred[y == c] == c)) for c in np.unique(y)}


def cross_validated_curve(X: np.ndarray, y: np.ndarray, features: Callable, levels,
                          *, n_splits: int = 10, seed: int = 0) -> dict:
    """Like :func:`cross_validated_accuracy` for *nested* features (PCA, FDA, a greedy
    selection path): ``features(X_train, y_train)`` returns ``transform(Z, l)`` giving the
    first l scores, so one fit per fold serves every level. Returns {l: pooled accuracy}."""
    X = np.asarray(X, dtype=float)
    y = np.asarray(y)
    k = np.unique(y).size
    levels = list(levels)
    folds = StratifiedKFold(n_splits=n_splits, shuffle=True, random_state=seed)

    def fold(X, y, train, test):
        transform = features(X[train], y[train])
        out = {}
        for l in levels:
            clf = KMeansClassifier(k, seed=seed).fit(transform(X[train], l), y[train])
            out[l] = int(np.sum(clf.predict(transform(X[test], l)) == y[test]))
        return out
    per_fold = _map_folds(fold, X, y, folds)
    return {l: sum(c[l] for c in per_fold) / y.shape[0] for l in levels}


def feature_report(X: np.ndarray, y: np.ndarray, estimator, *, classes=None,
                   n_splits: int = 10, seed: int = 0) -> dict:
    """How well a fitted linear feature extractor separates labelled pixels, for ``fit``.

    ``estimator``: fitted, with ``loadings_`` (m × l), scikit-learn's API (it is cloned and
    refitted on the training folds only); None: the columns of X are the scores already. Cross-validated accuracy and per-class recall of
    the scores X·W for k-means (the paper's protocol) and a linear classifier; ``sides``: per
    feature, the class means of its score with the class of the highest on the positive
    side (the L⁺ image outweighs L⁻ there) and the lowest on the negative. ``n_splits`` is
    capped by the smallest class."""
    from sklearn.base import clone
    X = np.asarray(X, dtype=float)
    y = np.asarray(y)
    labels = np.unique(y)
    names = [str(classes[int(c)]) if classes is not None else str(int(c)) for c in labels]
    folds = int(min([n_splits] + [int(np.sum(y == c)) for c in labels]))
    if labels.size < 2 or folds < 2:
        raise InputError("the feature report needs two classes of at least two pixels each")

    def features(A, b):
        if estimator is None:
            return lambda Z: Z
        e = clone(estimator).fit(A, b)
        return lambda Z: Z @ e.loadings_
    out = {"protocol": f"{folds}-fold stratified CV (seed {seed}); patterns refitted on the "
                       "training folds only", "accuracy": {}, "recall": {}}
    for clf in CLASSIFIERS:
        pred = cross_validated_predictions(X, y, features, n_splits=folds, seed=seed,
                                           classifier=clf)
        out["accuracy"][clf] = round(float(np.mean(pred == y)), 4)
        out["recall"][clf] = {n: round(float(np.mean(pred[y == c] == c)), 4)
                              for n, c in zip(names, labels)}
    out["sides"] = feature_sides(X if estimator is None else X @ estimator.loadings_, y,
                                 classes=classes)
    return out


def feature_sides(Z, y, *, classes=None) -> list[dict]:
    """Per feature (column of Z), the class means of its score, with the class of the
    highest on the positive side (the L⁺ image outweighs L⁻ there) and the lowest on the
    negative."""
    y = np.asarray(y)
    labels = np.unique(y)
    names = [str(classes[int(c)]) if classes is not None else str(int(c)) for c in labels]
    sides = []
    for k in range(Z.shape[1]):
        means = {n: float(Z[y == c, k].mean()) for n, c in zip(names, labels)}
        order = sorted(means, key=means.get)
        sides.append({"positive": order[-1], "negative": order[0],
                      "class_means": {n: round(v, 6) for n, v in means.items()}})
    return sides


# ---------------------------------------------------------------------------------------
# the classifier a design or fit records, and applies again to another capture
# ---------------------------------------------------------------------------------------
def record_classifiers(F, y, *, classes=None, seed: int = 0,
                       class_weight: str | None = None,
                       recall_floor: tuple | None = None) -> dict:
    """The two classifiers of this module fitted on features F (n × l) of labelled pixels,
    as plain values that :func:`recorded_predict` applies to another capture without
    refitting (what an inspection line does): ``kmeans`` (k = classes: the centres in the
    features' own coordinates and the class of each, matched by the Hungarian algorithm on
    these pixels) and ``linear`` (standardisation, then multinomial logistic regression:
    mean, scale, coefficients, intercepts; ``class_weight`` ``"balanced"``: fitted with
    every class weighing the same, for a rare defect; ``recall_floor`` = (label, floor):
    that class's logit raised to the floor on these pixels, :func:`with_recall_floor`).
    Labels are recorded as class names where ``classes`` (label → name) is given."""
    F = np.asarray(F, dtype=np.float64)
    y = np.asarray(y)
    labels = np.unique(y)
    km = KMeansClassifier(labels.size, seed=seed).fit(F, y)
    centre_labels = [int(km.classes_[c]) if c < km.classes_.size else -1
                     for c in km.mapping_]
    lin = _linear_classifier(seed, class_weight).fit(F, y)
    shift = None
    if recall_floor is not None:
        lin, shift = with_recall_floor(lin, F, y, *recall_floor)
    scaler, logreg = lin.steps[0][1], lin.steps[1][1]

    def name(label):
        return str(classes[int(label)]) if classes is not None and label >= 0 else int(label)
    return {"features": int(F.shape[1]), "fitted_on_pixels": int(F.shape[0]),
            "labels": [int(c) for c in labels], "class_names": [name(c) for c in labels],
            "kmeans": {"centres": km.km_.cluster_centers_.tolist(),
                       "centre_labels": centre_labels},
            "linear": {"mean": scaler.mean_.tolist(), "scale": scaler.scale_.tolist(),
                       "coef": logreg.coef_.tolist(), "intercept": logreg.intercept_.tolist(),
                       "labels": [int(c) for c in logreg.classes_],
                       "class_weight": class_weight or "none",
                       "recall_floor": None if recall_floor is None else {
                           "label": int(recall_floor[0]), "floor": float(recall_floor[1]),
                           "logit_shift": shift}}}


def recorded_predict(record: dict, F, classifier: str) -> np.ndarray:
    """Labels of the rows of F (n × l) by a classifier of :func:`record_classifiers`:
    ``"kmeans"`` (the nearest recorded centre's class; −1 for a centre no class got) or
    ``"linear"`` (the class of the largest decision value). The same predictions as the
    scikit-learn objects it was recorded from (a test compares them)."""
    F = np.asarray(F, dtype=np.float64)
    if F.ndim != 2 or F.shape[1] != record["features"]:
        raise InputError(f"the classifier was recorded for {record['features']} feature(s); "
                         f"got {F.shape[1] if F.ndim == 2 else F.shape}")
    if classifier == "kmeans":
        c = np.asarray(record["kmeans"]["centres"], dtype=np.float64)
        d = ((F[:, None, :] - c[None, :, :]) ** 2).sum(-1)
        return np.asarray(record["kmeans"]["centre_labels"])[np.argmin(d, axis=1)]
    if classifier == "linear":
        r = record["linear"]
        Z = (F - np.asarray(r["mean"])) / np.asarray(r["scale"])
        dec = Z @ np.asarray(r["coef"]).T + np.asarray(r["intercept"])
        labels = np.asarray(r["labels"])
        if dec.shape[1] == 1:  # two classes: one decision value, the second class above 0
            return labels[(dec[:, 0] > 0).astype(int)]
        return labels[np.argmax(dec, axis=1)]
    raise InputError(f"classifier must be one of {CLASSIFIERS}, got {classifier!r}")


def binomial_se(p: float, n: int) -> float:
    """The standard error of a share p of n pixels, with the Agresti–Coull adjustment (two
    hits and two misses added: p̃ = (pn + 2)/(n + 4), SE = √(p̃(1 − p̃)/(n + 4))): the
    binomial √(p(1 − p)/n) away from 0 and 1, and not zero at them, where a share of 1 over
    n pixels says the error rate is below ≈ 1/n, not that it is exactly 0."""
    n = max(int(n), 0)
    q = (p * n + 2.0) / (n + 4.0)
    return float(np.sqrt(q * (1.0 - q) / (n + 4.0)))


def accuracy_report(y, predictions: dict, *, classes=None) -> dict:
    """Accuracy and per-class recall of labelled pixels, each with its standard error
    (:func:`binomial_se`, n the pixels it is a share of), and the pixels per class:
    ``{"pixels", "pixels_per_class", "accuracy": {clf: {"value", "se"}}, "recall": {clf:
    {class: {"value", "se"}}}}``, classes named where ``classes`` (label → name) is given.
    ``predictions``: classifier name → predicted labels."""
    y = np.asarray(y)
    labels = np.unique(y)
    names = [str(classes[int(c)]) if classes is not None else str(int(c)) for c in labels]

    def share(hit):
        p, n = float(np.mean(hit)), int(hit.size)
        return {"value": round(p, 4), "se": round(binomial_se(p, n), 4)}
    return {"pixels": int(y.size),
            "pixels_per_class": {n: int(np.sum(y == c)) for n, c in zip(names, labels)},
            "accuracy": {k: share(p == y) for k, p in predictions.items()},
            "recall": {k: {n: share(p[y == c] == c) for n, c in zip(names, labels)}
                       for k, p in predictions.items()}}
