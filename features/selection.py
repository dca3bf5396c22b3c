"""Forward feature selection over the basis images (the paper's FS, section 4).

Greedy: start from no image; at each step add the basis image whose addition gives the best
k-means accuracy on the training pixels (k-means fitted and clusters matched to labels on the
same pixels — the selection never sees test pixels). The selected subset is itself the set of
patterns: basis patterns are non-negative, so every selected image is one capture.

For speed the criterion uses a stratified subsample of the training pixels (``max_pixels``)
and one k-means++ start of a small numpy k-means; the accuracy curve reported for FS is then computed by the usual
10-fold protocol, with the selection re-run inside every training fold.
"""
from __future__ import annotations

import numpy as np
from sklearn.base import BaseEstimator, TransformerMixin
from sklearn.utils.validation import check_X_y

from catadioptric.simulator.errors import InputError

from .evaluation import match_clusters
from .linear import check_classes_of, check_features

#: Basis images selected where ``n_features`` is not given (at most m): the report's curve.
DEFAULT_FEATURES = 50


def _lloyd(X, k, rng, iters=50):
    """Small, fast k-means (k-means++ start, Lloyd iterations) for the selection criterion;
    sklearn's per-call overhead would dominate on these small problems."""
    n = X.shape[0]
    centres = [X[rng.integers(n)]]
    d2 = np.sum((X - centres[0]) ** 2, axis=1)
    for _ in range(1, k):
        p = d2 / d2.sum() if d2.sum() > 0 else np.full(n, 1.0 / n)
        centres.append(X[rng.choice(n, p=p)])
        d2 = np.minimum(d2, np.sum((X - centres[-1]) ** 2, axis=1))
    c = np.array(centres)
    labels = np.zeros(n, dtype=np.int64)
    for it in range(iters):
        dist = ((X[:, None, :] - c[None]) ** 2).sum(-1)
        new = dist.argmin(1)
        if it and np.array_equal(new, labels):
            break
        labels = new
        for j in range(k):
            sel = labels == j
            if sel.any():
                c[j] = X[sel].mean(0)
    return labels


def _kmeans_accuracy(X, y, k, seed):
    labels = _lloyd(X, k, np.random.default_rng(seed))
    return float(np.mean(match_clusters(labels, y, k)[labels] == y))


class ForwardSelection(TransformerMixin, BaseEstimator):
    """Greedy forward selection of basis images by k-means accuracy.

    ``n_features``: the images to select (None: :data:`DEFAULT_FEATURES`, at most all m).
    Fitted attributes: ``selected_`` (indices in selection order), ``scores_`` (criterion after
    each step), ``loadings_`` (m × l indicator matrix, so ``transform(G) = G·W`` like the other
    extractors).
    """

    def __init__(self, n_features: int | None = None, max_pixels: int = 1000,
                 random_state: int = 0):
        self.n_features = n_features
        self.max_pixels = max_pixels
        self.random_state = random_state

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.target_tags.required = True  # selected by the accuracy on the labels
        return tags

    def fit(self, X, y):
        X, y = check_X_y(X, y, dtype=np.float64)
        n, m = X.shape
        l = min(DEFAULT_FEATURES, m) if self.n_features is None else self.n_features
        if not (isinstance(l, (int, np.integer)) and 1 <= l <= m):
            raise InputError(f"n_features must be in [1, m], got {l!r}: X has n_features = "
                             f"{m}, {m} feature(s)")
        classes, yi = check_classes_of(y, "ForwardSelection")
        k = classes.size
        rng = np.random.default_rng(self.random_state)
        if n > self.max_pixels:  # stratified subsample
            keep = np.concatenate([
                rng.choice(np.flatnonzero(yi == c),
                           max(1, int(round(self.max_pixels * np.mean(yi == c)))), replace=False)
                for c in range(k)])
            X, yi = X[keep], yi[keep]
        selected, scores = [], []
        remaining = list(range(m))
        for _ in range(l):
            best, best_score = None, -1.0
            for j in remaining:
                s = _kmeans_accuracy(X[:, selected + [j]], yi, k, self.random_state)
                if s > best_score:
                    best, best_score = j, s
            selected.append(best)
            remaining.remove(best)
            scores.append(best_score)
        self.selected_ = np.array(selected)
        self.scores_ = np.array(scores)
        w = np.zeros((m, l))
        w[self.selected_, np.arange(l)] = 1.0
        self.loadings_ = w
        self.n_features_in_ = m
        return self

    def transform(self, X):
        return check_features(self, X)[:, self.selected_]
