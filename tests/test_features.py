"""Feature extractors on synthetic data with known answers."""
import numpy as np
import pytest
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import FunctionTransformer

from catadioptric.features import FDA, NMF, PCA
from catadioptric.features.evaluation import cross_validated_accuracy, match_clusters
from catadioptric.features.selection import ForwardSelection
from catadioptric.simulator.errors import InputError

RNG = np.random.default_rng(3)


def _three_classes(n=600, m=12, informative=(2, 7)):
    y = np.repeat([0, 1, 2], n // 3)
    X = RNG.normal(1.0, 0.3, (n, m))
    means = np.array([[0, 0], [3, 0], [0, 3]])
    for k, j in enumerate(informative):
        X[:, j] += means[y, k]
    return np.abs(X), y


def test_fda_finds_the_discriminant_subspace():
    X, y = _three_classes()
    f = FDA(shrinkage=0.0).fit(X, y)
    assert f.loadings_.shape == (12, 2)
    w = np.abs(f.loadings_)
    assert set(np.argsort(-w.sum(1))[:2]) == {2, 7}
    assert cross_validated_accuracy(X, y, lambda A, b: FDA().fit(A, b).transform) > 0.95


def _angle(A, B):
    qa, _ = np.linalg.qr(A)
    qb, _ = np.linalg.qr(B)
    return np.degrees(np.arccos(np.clip(np.linalg.svd(qa.T @ qb, compute_uv=False).min(), -1, 1)))


def test_fda_against_scikit_learn():
    """γ = 0: the discriminant subspace equals scikit-learn's
    ``LinearDiscriminantAnalysis(solver="eigen")`` (same generalised eigenproblem, another
    implementation), and the scores' within-class covariance is the identity. γ = 1 (S_W
    shrunk to a multiple of I): the loadings span the principal axes of the class means
    weighted by √n_k — scikit-learn's PCA of those means."""
    from sklearn.decomposition import PCA as SkPCA
    from sklearn.discriminant_analysis import LinearDiscriminantAnalysis
    X, y = _three_classes(n=900, m=8)
    X = X + RNG.normal(0, 0.2, X.shape) @ RNG.normal(0, 1, (8, 8))  # correlated noise
    ours = FDA(shrinkage=0.0).fit(X, y)
    sk = LinearDiscriminantAnalysis(solver="eigen").fit(X, y)
    assert _angle(ours.loadings_, sk.scalings_[:, :2]) < 0.01
    # loadings are scaled to a pooled within-class covariance of the scores of I
    # (classes of 300: the mean of the three class covariances is the pooled one)
    s = ours.transform(X)
    within = np.mean([np.cov(s[y == k].T) for k in range(3)], 0)
    np.testing.assert_allclose(within, np.eye(2), atol=1e-6)
    one = FDA(shrinkage=1.0).fit(X, y)
    means = np.stack([X[y == k].mean(0) for k in range(3)])
    weighted = (means - X.mean(0)) * np.sqrt(np.bincount(y))[:, None]
    axes = SkPCA(n_components=2).fit(np.vstack([weighted, -weighted])).components_.T
    assert _angle(one.loadings_, axes) < 0.01


def test_cross_validation_does_not_leak():
    """A feature extractor that memorises its training pixels (1-NN on pixel identity) is
    at chance under leak-free CV on labels that carry no signal: if test pixels reached the
    fit, it would score ≈ 1. Bound: chance ± 4 binomial SE."""
    rng = np.random.default_rng(5)
    n = 600
    X = rng.random((n, 3))
    y = rng.integers(0, 2, n)

    def memorise(A, b):
        def transform(Z):
            d = ((Z[:, None, :] - A[None]) ** 2).sum(-1)
            return b[d.argmin(1)][:, None].astype(float)
        return transform
    acc = cross_validated_accuracy(X, y, memorise, n_splits=5)
    assert abs(acc - 0.5) < 4 * np.sqrt(0.25 / n)


def test_pca_loadings_orthonormal_and_sklearn_compatible():
    X, _ = _three_classes()
    p = PCA(n_components=3).fit(X)
    np.testing.assert_allclose(p.loadings_.T @ p.loadings_, np.eye(3), atol=1e-10)
    pipe = make_pipeline(FunctionTransformer(np.sqrt), PCA(n_components=2)).fit(X)
    assert pipe.transform(X).shape == (600, 2)


def test_nmf_recovers_known_non_negative_factors():
    """Data made of 3 known non-negative patterns with non-negative coefficients (and
    no noise): NMF recovers the patterns (cosine similarity > 0.99 after matching), and the
    loadings are emittable (non-negative)."""
    rng = np.random.default_rng(2)
    C = np.zeros((12, 3))
    C[[0, 1, 2], 0], C[[4, 5], 1], C[[8, 9, 10, 11], 2] = 1.0, 1.0, 1.0
    C += 0.05 * rng.random(C.shape)
    H = rng.gamma(2.0, 1.0, (500, 3))
    n = NMF(n_components=3, max_iter=2000).fit(H @ C.T)
    assert np.all(n.loadings_ >= 0)
    a = n.loadings_ / np.linalg.norm(n.loadings_, axis=0)
    b = C / np.linalg.norm(C, axis=0)
    assert np.all((b.T @ a).max(1) > 0.99)
    with pytest.raises(ValueError, match="non-negative"):
        NMF().fit(-H @ C.T)


def test_forward_selection_picks_informative_images_first():
    X, y = _three_classes()
    fs = ForwardSelection(n_features=3).fit(X, y)
    assert set(fs.selected_[:2]) == {2, 7}
    assert fs.scores_[1] > 0.9 and fs.loadings_.shape == (12, 3)
    np.testing.assert_allclose(fs.transform(X), X[:, fs.selected_])


def test_hungarian_matching():
    clusters = np.array([2, 2, 0, 0, 1, 1])
    labels = np.array([0, 0, 1, 1, 2, 2])
    assert match_clusters(clusters, labels, 3).tolist() == [1, 2, 0]


@pytest.mark.parametrize("est, kw", [(FDA, dict(n_components=5)), (FDA, dict(shrinkage=2.0)),
                                     (PCA, dict(n_components=0)), (ForwardSelection, dict(n_features=99))])
def test_bad_parameters(est, kw):
    X, y = _three_classes()
    with pytest.raises(ValueError):
        est(**kw).fit(X, y)


def test_classifier_handles_arbitrary_label_values():
    from catadioptric.features.evaluation import KMeansClassifier
    X, y = _three_classes()
    labels = np.array([5, 7, 9])[y]
    pred = KMeansClassifier(3, seed=0).fit(X[:, [2, 7]], labels).predict(X[:, [2, 7]])
    assert set(np.unique(pred)) <= {5, 7, 9} and np.mean(pred == labels) > 0.95


def test_balanced_fda_equals_size_weighted_fda_on_equalised_classes():
    """class_weight="balanced" weighs every class the same: on classes of 40, 80 and 160
    pixels it spans the same subspace as the size-weighted FDA (eq. 17) fitted on the same
    data with each class's rows repeated to 160 (an independent route to equal weights),
    for γ = 0 and γ = 0.3; on the unequal data the two differ. Its scores' mean class
    covariance is the identity."""
    X, y = _three_classes(n=900, m=6, informative=(1, 4))
    keep = np.concatenate([np.flatnonzero(y == k)[:n] for k, n in enumerate((40, 80, 160))])
    X, y = X[keep] + RNG.normal(0, 0.3, (keep.size, 6)) @ RNG.normal(0, 1, (6, 6)), y[keep]
    rep = np.concatenate([np.tile(np.flatnonzero(y == k), 160 // n)
                          for k, n in enumerate((40, 80, 160))])
    for g in (0.0, 0.3):
        bal = FDA(shrinkage=g, class_weight="balanced").fit(X, y)
        ref = FDA(shrinkage=g).fit(X[rep], y[rep])
        assert _angle(bal.loadings_, ref.loadings_) < 1e-4  # [deg]: float round-off
    assert _angle(FDA(shrinkage=0.0).fit(X, y).loadings_,
                  FDA(shrinkage=0.0, class_weight="balanced").fit(X, y).loadings_) > 0.01
    s = FDA(shrinkage=0.0, class_weight="balanced").fit(X, y).transform(X)
    within = np.mean([np.cov(s[y == k].T, bias=True) for k in range(3)], 0)
    np.testing.assert_allclose(within, np.eye(2), atol=1e-8)
    with pytest.raises(InputError):
        FDA(class_weight="equal").fit(X, y)


def test_recall_weighted_by_class_share_is_the_accuracy():
    """An identity of the pooled CV predictions, on imbalanced synthetic classes: Σ_c
    share_c · recall_c equals the accuracy of the same folds."""
    from catadioptric.features.evaluation import cross_validated_recall
    rng = np.random.default_rng(4)
    y = np.repeat([0, 1, 2], [900, 60, 40])
    X = rng.standard_normal((y.size, 3)) + np.array([[0, 0, 0], [1.2, 0, 0], [0, 3, 0]])[y]
    ident = lambda A, b: (lambda Z: Z)  # noqa: E731
    acc = cross_validated_accuracy(X, y, ident, n_splits=5)
    rec = cross_validated_recall(X, y, ident, n_splits=5)
    share = np.bincount(y) / y.size
    assert sum(share[c] * rec[c] for c in rec) == pytest.approx(acc, abs=1e-12)
    assert rec[2] > 0.9  # the small class 3σ away from the others is found


def test_feature_report_against_the_bayes_rate():
    """fit's account of a feature, against a closed form: two classes N(0, 1) and N(d, 1)
    along the score (equal priors) are told apart at best with accuracy Φ(d/2) — what the
    cross-validated linear classifier and k-means (threshold at the midpoint) reach within
    4 standard errors (n = 4000: SE ≈ 0.006); the positive side is the class with the
    higher mean."""
    import math
    from catadioptric.features.evaluation import feature_report
    rng = np.random.default_rng(3)
    n, d = 2000, 2.0
    y = np.repeat([0, 1], n)
    X = np.column_stack([rng.standard_normal(2 * n) + d * y, rng.standard_normal(2 * n)])
    bayes = 0.5 * (1 + math.erf(d / 2 / math.sqrt(2)))
    se = math.sqrt(bayes * (1 - bayes) / (2 * n))
    r = feature_report(X[:, :1], y, None, classes=["a", "b"])
    for clf in ("kmeans", "linear"):
        assert abs(r["accuracy"][clf] - bayes) < 4 * se + 0.005, (clf, r["accuracy"], bayes)
        assert set(r["recall"][clf]) == {"a", "b"}
    assert r["sides"][0]["positive"] == "b" and r["sides"][0]["negative"] == "a"
    assert "10-fold" in r["protocol"]


def test_small_cross_validations_on_one_thread_or_in_parallel_give_the_same_accuracies(
        monkeypatch):
    """Below ``ONE_THREAD_BELOW`` pixels the CV runs k-means and BLAS on one thread (faster
    on small problems); with the threshold at 0 it runs on the machine's threads: the pooled
    accuracies of a noisy three-class problem (nested PCA levels and FDA) must not move."""
    import catadioptric.features.evaluation as ev
    rng = np.random.default_rng(4)
    y = np.repeat([0, 1, 2], 400)
    X = rng.standard_normal((1200, 12)) + 0.8 * np.eye(3)[y] @ rng.standard_normal((3, 12))
    def run():
        curve = ev.cross_validated_curve(
            X, y, lambda A, b: (lambda Z, l, p=PCA(n_components=6).fit(A): p.transform(Z)[:, :l]),
            range(1, 7), n_splits=5, seed=2)
        acc = ev.cross_validated_accuracy(X, y, lambda A, b: FDA().fit(A, b).transform,
                                          n_splits=5, seed=2)
        return curve, acc
    one = run()
    monkeypatch.setattr(ev, "ONE_THREAD_BELOW", 0)
    assert run() == one
    assert 0.4 < one[1] < 1.0  # informative, not trivially separable
    # from PARALLEL_FROM pixels on the folds run in parallel processes (loky): the same
    # accuracies again, and the predictions of every pixel
    monkeypatch.setattr(ev, "ONE_THREAD_BELOW", 50_000)
    assert X.shape[0] < ev.PARALLEL_FROM
    serial_pred = ev.cross_validated_predictions(X, y, lambda A, b: FDA().fit(A, b).transform,
                                                 n_splits=5, seed=2)
    monkeypatch.setattr(ev, "PARALLEL_FROM", 100)
    monkeypatch.setattr("joblib.cpu_count", lambda *a, **k: 2)  # also on a 1-core machine
    assert ev._fold_jobs(X.shape[0], 5) == 2
    assert run() == one
    np.testing.assert_array_equal(ev.cross_validated_predictions(
        X, y, lambda A, b: FDA().fit(A, b).transform, n_splits=5, seed=2), serial_pred)
