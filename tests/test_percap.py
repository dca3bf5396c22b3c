"""The per-cap rule of the benchmarks and tests (``benchmarks/percap.py``) against
synthetic renders whose noise is known: white noise of σ per pixel, so that a class mean
of n pixels over N seeds has the SE σ / √(nN) exactly (the oracle), and chance alone puts
the caps beyond 3 SE that Student's t says."""
import numpy as np
import pytest

from benchmarks.percap import bias, class_caps


def _labels(rng, shape=(32, 32)):
    return (rng.random(shape) < 0.3).astype(int)  # class 1: ≈ 300 px over 16 tiles


def test_the_se_from_tiles_and_seeds_is_the_known_noise():
    """8 seeds of white noise (σ 0.3 per pixel, 40 caps): the SE of each cap's class mean
    is σ/√(nN) within its own sampling error (dof (N − 1)·T ≈ 112: relative SD of the SE
    ≈ 1/√(2·112) ≈ 7 %; 4 × that bounds the mean ratio over 40 caps comfortably), and the
    degrees of freedom are (N − 1) × tiles."""
    rng = np.random.default_rng(1)
    labels = _labels(rng)
    sigma, N = 0.3, 8
    x = rng.normal(1.0, sigma, (N, 40, 32, 32))
    n = int((labels == 1).sum())
    mean, se, dof = class_caps(x, labels, 1)
    tiles = len(np.unique((np.nonzero(labels == 1)[0] // 8) * 4 + np.nonzero(labels == 1)[1] // 8))
    assert dof == (N - 1) * tiles
    ratio = se / (sigma / np.sqrt(n * N))
    assert abs(ratio.mean() - 1) < 4 * 0.07 / np.sqrt(40), ratio.mean()
    assert np.allclose(mean, x[:, :, labels == 1].mean(axis=(0, 2)))


def test_two_seeds_give_the_rule_of_before():
    """N = 2: SE² = Σ_t (n_t D_t / n)², D_t the tile's mean of (a − b)/2 (written out here
    as the benchmarks had it)."""
    rng = np.random.default_rng(2)
    labels = _labels(rng)
    a, b = rng.normal(1.0, 0.3, (2, 5, 32, 32))
    rows, cols = np.nonzero(labels == 1)
    t = (rows // 8) * 4 + cols // 8
    d = 0.5 * (a[:, rows, cols] - b[:, rows, cols])
    want = np.sqrt(sum((d[:, t == u].sum(1) / len(rows)) ** 2 for u in np.unique(t)))
    assert np.allclose(class_caps([a, b], labels, 1)[1], want, rtol=1e-12)


def test_caps_beyond_by_chance_are_what_student_t_says():
    """No bias, 4 seeds a side, floor 0: over 100 trials × 20 caps the fraction beyond 3 SE
    is the expected_beyond the rule reports (per cap ≈ 0.3–0.4 %: 2000 caps, Poisson SE
    ≈ √7 ≈ 2.6 caps; 3 SE of it allowed), and with a 10 % bias on every cap at SE ≈ 1.2 %
    every cap is beyond (z ≈ 8)."""
    rng = np.random.default_rng(3)
    labels = _labels(rng)
    beyond, expected = 0, 0.0
    for _ in range(100):
        x, r = rng.normal(1.0, 0.3, (2, 4, 20, 32, 32))
        v = bias(x, r, labels, ["a", "b"], floor=0.0)["b"]
        beyond += len(v["caps_beyond"])
        expected += v["expected_beyond"]
    assert abs(beyond - expected) < 3 * np.sqrt(expected) + 1, (beyond, expected)
    x, r = rng.normal(1.0, 0.3, (2, 4, 20, 32, 32))
    v = bias(1.10 * x, r, labels, ["a", "b"], floor=0.02)["b"]
    assert len(v["caps_beyond"]) == 20 and v["expected_beyond"] < 1


def test_one_render_is_refused():
    labels = np.ones((8, 8), int)
    with pytest.raises(ValueError, match="N ≥ 2"):
        class_caps(np.ones((1, 3, 8, 8)), labels, 1)
