"""Optical FDA scores s⁺·g(L⁺) − s⁻·g(L⁻) equal the image-space scores G·w (eqs. 11–16).

Noise-derived bound. Every image is rendered twice with independent seeds (1 and 2). For a
score image, half the mean squared difference between the two renders estimates its noise
variance: σ²_opt from the optical pairs, σ²_dig from G·w. If optical and image-space scores
agree in expectation, RMS(optical₁ − digital₁) ≈ √(σ²_opt + σ²_dig). (σ²_dig is conservative:
W is fitted on G₁, which makes G₁·w a little less noisy than G₂·w.) With ~800 scored pixels an
RMS estimate has a relative standard error of about 1/√(2n) ≈ 2.5 % for Gaussian noise;
heavy-tailed Monte Carlo noise roughly doubles it, so the factor 1.25 allows ≈ 5 standard
errors. A power check shows the bound catches a real error: a combination with the wrong
scale (10 %) on the negative part fails it.
"""
import numpy as np
import pytest

from catadioptric.features import FDA
from catadioptric.features.optical import optical_scores, pattern_pairs
from catadioptric.scenes.pcb import PCB, PCBParams
from catadioptric.simulator.optics.geometry import DeviceGeometry
from catadioptric.simulator.optics.patterns import BasisPatterns, basis_series
from catadioptric.simulator.rendering.render import Renderer
from catadioptric.simulator.rendering.scene import DistantScene

FACTOR = 1.25


@pytest.fixture(scope="module")
def data():
    basis = BasisPatterns.regular(DeviceGeometry(), m=30, delta_deg=20)
    pcb = PCB(PCBParams(texture_res=128))
    scene = DistantScene(pcb.mitsuba_shapes(), basis, resolution=32, max_depth=2,
                         envmap_width=256, sampler="multijitter")
    labels = pcb.pixel_labels(scene.pixel_points(4)).ravel()
    mask = labels >= 0
    # as in the demo: direct light, more emitter samples for the broad optical patterns
    g1, g2 = (Renderer(scene, spp=16, seed=s, emitter_samples=16) for s in (1, 2))
    r1, r2 = (Renderer(scene, spp=16, seed=s, emitter_samples=64) for s in (1, 2))
    series = basis_series(basis)
    G1 = g1.render(series).reshape(basis.m, -1).T
    G2 = g2.render(series).reshape(basis.m, -1).T
    fda = FDA(shrinkage=0.3).fit(G1[mask], labels[mask])
    pairs = pattern_pairs(fda.loadings_, basis, prefix="fda_")
    O1 = optical_scores(pairs, r1).reshape(len(pairs), -1)
    O2 = optical_scores(pairs, r2).reshape(len(pairs), -1)
    return dict(basis=basis, mask=mask, G1=G1, G2=G2, W=fda.loadings_, pairs=pairs, O1=O1,
                O2=O2, r1=r1)


def _bound(d, k):
    m = d["mask"]
    dig1, dig2 = (d["G1"] @ d["W"][:, k])[m], (d["G2"] @ d["W"][:, k])[m]
    o1, o2 = d["O1"][k][m], d["O2"][k][m]
    var_opt = np.mean((o1 - o2) ** 2) / 2
    var_dig = np.mean((dig1 - dig2) ** 2) / 2
    return FACTOR * np.sqrt(var_opt + var_dig), dig1, o1


@pytest.mark.parametrize("k", [0, 1])
def test_optical_equals_image_space_within_noise(data, k):
    bound, dig, opt = _bound(data, k)
    rms = np.sqrt(np.mean((opt - dig) ** 2))
    print(f"fda_{k + 1}: rms {rms:.4g}, bound {bound:.4g}, score std {dig.std():.4g}")
    assert rms <= bound
    assert dig.std() > 3 * bound  # the score carries signal well above the noise


def test_bound_has_power(data):
    """A 10 % error in the scale of the negative part must break the bound."""
    k = 0
    pair = data["pairs"][k]
    assert pair.scale_neg > 0 and pair.scale_pos > 0
    imgs = data["r1"].render(pair.patterns).reshape(2, -1)
    wrong = pair.scale_pos * imgs[0] - 0.9 * pair.scale_neg * imgs[1]
    bound, dig, _ = _bound(data, k)
    assert np.sqrt(np.mean((wrong[data["mask"]] - dig) ** 2)) > bound


def _synthetic(rng, n, noise, *, bias=0.0, tails=None):
    """Two renders of each side of a score image: truth t (std 1), per-pixel noise scale
    varying 10× over the image, Gaussian or Student-t (``tails`` degrees of freedom, unit
    variance) — the heavy tails of glossy Monte Carlo estimates."""
    t = rng.standard_normal(n)
    scale = noise * np.exp(rng.uniform(-1.15, 1.15, n))

    def draw():
        if tails is None:
            return rng.standard_normal(n)
        return rng.standard_t(tails, n) / np.sqrt(tails / (tails - 2))
    o = [t + bias + scale * draw() for _ in range(2)]
    g = [t + scale * draw() for _ in range(2)]
    return o[0], o[1], g[0], g[1]


@pytest.mark.parametrize("tails", [None, 2.5])
def test_optical_check_is_calibrated_and_has_power(tails):
    """The check's bound against an oracle: synthetic scores whose truth is known, over the
    283 scored pixels of a 24² device-rung demo. With agreement (no bias) it passes in all
    of 400 trials (its nominal false-alarm rate is 3e-5 per trial, so a failure here is a
    broken bound, not bad luck), for Gaussian noise and for Student-t noise with 2.5
    degrees of freedom (heavy tails: the device rung's differences show sample kurtoses of
    14–60); with a bias equal to the RMS noise of the difference of the means (0.15 here:
    E[scale²] = 0.01·sinh(2.3)/2.3) it fails in at least 90 % of them (measured 92.8 / 92.5 %;
    the old rule, 1.25 × the two-render noise: 97.5 / 95.5 %, at the price of false alarms:
    it passed 99.5 / 99.75 % of the null trials here, and failed 1 of 4 device-rung demos
    at 24² (seed pairs of the series) that the new rule passes). Deterministic (fixed
    seeds)."""
    from catadioptric.features.optical import optical_check
    rng = np.random.default_rng(7)
    n, noise = 283, 0.1
    ok = [optical_check(*_synthetic(rng, n, noise, tails=tails))["passed"]
          for _ in range(400)]
    assert all(ok), ok.count(False)
    caught = [not optical_check(*_synthetic(rng, n, noise, bias=0.15, tails=tails))["passed"]
              for _ in range(400)]
    assert np.mean(caught) >= 0.90, np.mean(caught)


def test_optical_check_refuses_too_few_pixels():
    from catadioptric.features.optical import optical_check
    from catadioptric.simulator.errors import InputError
    a = np.arange(10.0)
    with pytest.raises(InputError, match="30 scored pixels"):
        optical_check(a, a, a, a)
