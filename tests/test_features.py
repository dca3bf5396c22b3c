"""Feature extractors on synthetic data with known answers."""
import numpy as np
import pytest
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import FunctionTransformer

from features import FDA, NMF, PCA
from features.evaluation import cross_validated_accuracy, match_clusters
from features.selection import ForwardSelection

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
    # scores are G·W without centring (what optics computes)
    np.testing.assert_allclose(f.transform(X), X @ f.loadings_)
    assert cross_validated_accuracy(X, y, lambda A, b: FDA().fit(A, b).transform) > 0.95


def test_pca_loadings_orthonormal_and_sklearn_compatible():
    X, _ = _three_classes()
    p = PCA(n_components=3).fit(X)
    np.testing.assert_allclose(p.loadings_.T @ p.loadings_, np.eye(3), atol=1e-10)
    pipe = make_pipeline(FunctionTransformer(np.sqrt), PCA(n_components=2)).fit(X)
    assert pipe.transform(X).shape == (600, 2)


def test_nmf_patterns_are_emittable():
    X, _ = _three_classes()
    n = NMF(n_components=3).fit(X)
    assert np.all(n.loadings_ >= 0) and np.allclose(n.loadings_.max(0), 1.0)
    with pytest.raises(ValueError, match="non-negative"):
        NMF().fit(-X)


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
    from features.evaluation import KMeansClassifier
    X, y = _three_classes()
    labels = np.array([5, 7, 9])[y]
    pred = KMeansClassifier(3, seed=0).fit(X[:, [2, 7]], labels).predict(X[:, [2, 7]])
    assert set(np.unique(pred)) <= {5, 7, 9} and np.mean(pred == labels) > 0.95
