"""Linear feature extractors whose loadings are illumination patterns (paper eqs. 8–10, 17).

Both follow scikit-learn's estimator API (``fit``, ``transform``, fitted attributes ending in
``_``). ``loadings_`` is W of shape (m, l): column k is the loading vector w_k, a pattern over
the m basis images. ``transform(G) = G·W`` (eq. 9) *without centring*, because that is what
the optics computes: the image under L_k = Σ_j w_jk L_j is Σ_j w_jk g_j (eq. 11–13), and no
pattern can subtract a mean. A constant offset per feature changes nothing for k-means.

Signs are made deterministic: each loading is flipped so that its entry of largest magnitude
is positive.
"""
from __future__ import annotations

import numpy as np
import scipy.linalg
from sklearn.base import BaseEstimator, TransformerMixin
from sklearn.utils.validation import check_array, check_is_fitted, check_X_y

from catadioptric.simulator.errors import InputError


def _fix_signs(w: np.ndarray) -> np.ndarray:
    idx = np.argmax(np.abs(w), axis=0)
    s = np.sign(w[idx, np.arange(w.shape[1])])
    s[s == 0] = 1
    return w * s


def check_features(est, X) -> np.ndarray:
    """X (n × m) for ``transform`` of a fitted extractor: as many features (basis images) as
    it was fitted on (``n_features_in_``), in scikit-learn's wording."""
    check_is_fitted(est, "loadings_")
    X = check_array(X, dtype=np.float64)
    if X.shape[1] != est.n_features_in_:
        raise InputError(f"X has {X.shape[1]} features, but {type(est).__name__} is expecting "
                         f"{est.n_features_in_} features as input")
    return X


def check_classes_of(y, name: str) -> tuple:
    """(classes, codes) of the labels a supervised extractor is fitted on: at least two
    classes (one line otherwise, in scikit-learn's wording for a single one)."""
    classes, codes = np.unique(y, return_inverse=True)
    if classes.size < 2:
        raise InputError(f"{name} needs at least two classes; got {classes.size} class")
    return classes, codes


class _Linear(TransformerMixin, BaseEstimator):
    def transform(self, X):
        """Scores G·W [same units as G], shape (n, l)."""
        return check_features(self, X) @ self.loadings_

    @property
    def components_(self):
        """W transposed, shape (l, m), as scikit-learn names it."""
        check_is_fitted(self, "loadings_")
        return self.loadings_.T


class FDA(_Linear):
    """Fisher's linear discriminant analysis (eq. 17) with shrinkage of S_W.

    Parameters
    ----------
    n_components:
        Number of discriminants l ≤ c − 1 (default c − 1).
    shrinkage:
        γ in [0, 1]: S_W ← (1 − γ)·S_W + γ·(tr S_W / m)·I, which keeps a singular
        within-class scatter invertible (e.g. dark basis images with no variance).
    class_weight:
        ``"size"`` (eq. 17: S_B and S_W sum over pixels, so large classes dominate) or
        ``"balanced"`` (every class weighs the same: S_B over the class means about their
        unweighted mean, S_W the mean of the class covariances) — for small classes such as
        defects, which the size-weighted criterion sacrifices to the majority.

    Fitted attributes: ``classes_``, ``means_`` (c, m), ``loadings_`` (m, l) scaled so that the
    pooled within-class covariance of the scores is the identity, ``eigenvalues_`` (l,).
    """

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.target_tags.required = True  # the classes' labels: a supervised projection
        return tags

    def __init__(self, n_components: int | None = None, shrinkage: float = 1e-3,
                 class_weight: str = "size"):
        self.n_components = n_components
        self.shrinkage = shrinkage
        self.class_weight = class_weight

    def fit(self, X, y):
        X, y = check_X_y(X, y, dtype=np.float64)
        if not (0.0 <= self.shrinkage <= 1.0):
            raise InputError(f"shrinkage must be in [0, 1], got {self.shrinkage!r}")
        if self.class_weight not in ("size", "balanced"):
            raise InputError(f"class_weight must be 'size' or 'balanced', got "
                             f"{self.class_weight!r}")
        self.classes_, yi = check_classes_of(y, "FDA")
        c = self.classes_.size
        l = c - 1 if self.n_components is None else self.n_components
        if not (isinstance(l, (int, np.integer)) and 1 <= l <= c - 1):
            raise InputError(f"n_components must be in [1, c - 1 = {c - 1}], got {l!r}")
        n, m = X.shape
        mean = X.mean(axis=0)
        self.means_ = np.stack([X[yi == k].mean(axis=0) for k in range(c)])
        centred = X - self.means_[yi]
        counts = np.bincount(yi)
        if self.class_weight == "size":
            sw = centred.T @ centred
            d = self.means_ - mean
            sb = (d * counts[:, None]).T @ d
            scale = np.sqrt(max(n - c, 1))  # pooled within-class covariance of scores = I
        else:
            sw = sum(centred[yi == k].T @ centred[yi == k] / counts[k] for k in range(c)) / c
            d = self.means_ - self.means_.mean(axis=0)
            sb = d.T @ d / c
            scale = 1.0  # mean class covariance of the scores = I
        g = self.shrinkage
        sw = (1 - g) * sw + g * np.trace(sw) / m * np.eye(m)
        vals, vecs = scipy.linalg.eigh(sb, sw)
        order = np.argsort(vals)[::-1][:l]
        w = vecs[:, order] * scale
        self.eigenvalues_ = vals[order]
        self.loadings_ = _fix_signs(w)
        self.n_features_in_ = m
        return self


class PCA(_Linear):
    """Principal component analysis; loadings are the unit principal axes.

    Fitted attributes: ``mean_`` (m,), ``loadings_`` (m, l), ``explained_variance_`` (l,),
    ``explained_variance_ratio_`` (l,).
    """

    def __init__(self, n_components: int = 2):
        self.n_components = n_components

    def fit(self, X, y=None):
        X = check_array(X, dtype=np.float64)
        n, m = X.shape
        l = self.n_components
        if not (isinstance(l, (int, np.integer)) and 1 <= l <= min(n, m)):
            raise InputError(f"n_components must be in [1, {min(n, m)}], got {l!r}")
        self.mean_ = X.mean(axis=0)
        _, s, vt = np.linalg.svd(X - self.mean_, full_matrices=False)
        var = s ** 2 / max(n - 1, 1)
        self.explained_variance_ = var[:l]
        self.explained_variance_ratio_ = var[:l] / var.sum()
        self.loadings_ = _fix_signs(vt[:l].T.copy())
        self.n_features_in_ = m
        return self


class NMF(_Linear):
    """Non-negative matrix factorisation G ≈ H·Cᵀ (scikit-learn's ``NMF``); the non-negative
    components C (m × l) are the loadings, so each is *one* emittable pattern (no ± pair).

    The optical feature is the projection ``G·w_k`` (the image under L_k = Σ_j w_jk L_j),
    not NMF's own non-negative least-squares coefficients, which no single capture gives.
    Components are scaled to unit maximum (a pattern at full projector output). Fitted
    attributes: ``loadings_``, ``reconstruction_err_``, ``n_iter_``, ``converged_``.
    """

    def __init__(self, n_components: int = 2, max_iter: int = 500, random_state: int = 0):
        self.n_components = n_components
        self.max_iter = max_iter
        self.random_state = random_state

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.input_tags.positive_only = True  # radiances: a factorisation into patterns ≥ 0
        return tags

    def fit(self, X, y=None):
        from sklearn.decomposition import NMF as _SkNMF
        X = check_array(X, dtype=np.float64)
        if np.any(X < 0):
            raise InputError("Negative values in data passed to NMF: it needs a non-negative "
                             "illumination series")
        n, m = X.shape
        l = self.n_components
        if not (isinstance(l, (int, np.integer)) and 1 <= l <= m):
            raise InputError(f"n_components must be in [1, {m}], got {l!r}")
        import warnings

        from sklearn.exceptions import ConvergenceWarning
        scale = X.mean() or 1.0
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", ConvergenceWarning)
            model = _SkNMF(n_components=l, init="nndsvda", max_iter=self.max_iter,
                           random_state=self.random_state).fit(X / scale)
        # not converged within max_iter: recorded, not fatal (the patterns are still usable)
        self.converged_ = not any(issubclass(w.category, ConvergenceWarning) for w in caught)
        self.n_iter_ = int(model.n_iter_)
        c = model.components_.T  # (m, l)
        c = c / np.maximum(c.max(axis=0, keepdims=True), 1e-300)
        self.loadings_ = c
        self.reconstruction_err_ = float(model.reconstruction_err_) * scale
        self.n_features_in_ = m
        return self
