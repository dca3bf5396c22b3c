import math

import numpy as np
import pytest

from catadioptric.simulator.optics.geometry import DeviceGeometry, cap_solid_angle, central_angle
from catadioptric.simulator.optics.patterns import (
    BasisPatterns,
    EnvmapRaster,
    Pattern,
    ProjectorRaster,
    basis_series,
    fibonacci_band,
    ring_directions,
    split_pattern,
    uniform_pattern,
)

GEOM = DeviceGeometry()
BASIS = BasisPatterns.regular(GEOM)
RNG = np.random.default_rng(7)


def test_ring_layout():
    th, ph = ring_directions(60, GEOM.theta_min)
    assert th.size == 60
    assert np.all((th > GEOM.theta_min) & (th < math.pi / 2))
    assert np.unique(th.round(9), return_counts=True)[1].tolist() == [8, 14, 18, 20]
    for m in (1, 7, 25, 100):
        assert ring_directions(m, GEOM.theta_min)[0].size == m


def test_default_caps_do_not_overlap_and_lie_in_band():
    assert not BASIS.overlapping
    assert np.all(BASIS.theta - BASIS.delta / 2 >= BASIS.theta_min)
    assert np.all(BASIS.theta + BASIS.delta / 2 <= math.pi / 2)


def test_envmap_cap_solid_angles():
    r = EnvmapRaster(BASIS, width=512)
    sa = r.texel_solid_angles()
    assert sa.sum() == pytest.approx(4 * math.pi, rel=1e-12)
    caps = r.matrix.T @ sa.ravel()
    # supersampled edges: error well below 0.1 % of a cap
    np.testing.assert_allclose(caps, cap_solid_angle(BASIS.delta), rtol=1e-3)
    band = (r.band * sa.ravel()).sum()
    assert band == pytest.approx(2 * math.pi * (math.cos(GEOM.theta_min) - 0.0), rel=1e-4)


def test_projector_cap_areas_through_phi():
    """Cap j in the projector plane covers ∫_cap dA/dω dω = ∫ f²/cos⁴(θ/2) dω."""
    r = ProjectorRaster(BASIS, GEOM, resolution=400, supersample=8)
    areas = np.asarray(r.matrix.sum(axis=0)).ravel() * r.pixel_mm ** 2
    th, ph = fibonacci_band(400000, 0.0, math.pi / 2)
    dom = 2 * math.pi / th.size
    mem = BASIS.membership(th, ph)
    f = GEOM.focal_length_mm
    expect = (mem * (f ** 2 / np.cos(th / 2) ** 4)[:, None]).sum(0) * dom
    np.testing.assert_allclose(areas, expect, rtol=0.01)


def test_projector_pixels_map_into_their_cap():
    r = ProjectorRaster(BASIS, GEOM, resolution=200, supersample=4)
    th, ph, _ = r._centres()
    full = r.matrix.toarray() == 1.0
    for j in (0, 20, 59):
        d = central_angle(th[full[:, j]], ph[full[:, j]], BASIS.theta[j], BASIS.phi[j])
        assert d.size > 0 and d.max() <= BASIS.delta / 2


def test_split_identity():
    """L = s⁺·L⁺ − s⁻·L⁻ (eq. 15) at random directions; parts in the projector range."""
    th, ph = fibonacci_band(5000, GEOM.theta_min, math.pi / 2)
    th = np.concatenate([th, BASIS.theta])
    ph = np.concatenate([ph, BASIS.phi])
    for _ in range(5):
        w = RNG.normal(size=BASIS.m)
        pair = split_pattern(w, BASIS, name="x")
        lp = BASIS.evaluate(pair.positive.weights, th, ph)
        ln = BASIS.evaluate(pair.negative.weights, th, ph)
        np.testing.assert_allclose(pair.scale_pos * lp - pair.scale_neg * ln,
                                   BASIS.evaluate(w, th, ph), atol=1e-12)
        for part in (lp, ln):
            assert part.min() >= 0 and part.max() == pytest.approx(1.0)


def test_split_with_overlapping_caps_scales_by_peak():
    b = BasisPatterns.regular(GEOM, m=60, delta_deg=30)
    assert b.overlapping
    pair = split_pattern(np.ones(60), b, name="o")
    assert pair.scale_pos > 1.0 + 1e-9  # overlaps add up above the largest weight
    assert pair.scale_neg == 0 and pair.n_images == 1


def test_split_all_positive_needs_one_image():
    pair = split_pattern(np.abs(RNG.normal(size=BASIS.m)), BASIS)
    assert pair.n_images == 1
    assert pair.combine({pair.positive.name: np.ones(3)}).tolist() == [pair.scale_pos] * 3


def test_uniform_and_basis_patterns():
    r = EnvmapRaster(BASIS, width=64)
    assert r.image(uniform_pattern()).max() == pytest.approx(1.0)
    series = basis_series(BASIS)
    assert len(series) == 60 and len({p.name for p in series}) == 60


@pytest.mark.parametrize("fn, word", [
    (lambda: BasisPatterns.regular(GEOM, m=0), "m"),
    (lambda: BasisPatterns.regular(GEOM, delta_deg=-3), "delta_deg"),
    (lambda: Pattern("neg", -np.ones(60)), "negative"),
    (lambda: split_pattern(np.ones(5), BASIS), "shape"),
    (lambda: EnvmapRaster(BASIS, width=7), "width"),
])
def test_bad_input(fn, word):
    with pytest.raises(ValueError, match=word):
        fn()
