"""The faceted Fresnel lens: a closed solid, Snell-designed facets, residual errors as derived."""
import math

import numpy as np
import pytest

from catadioptric.simulator.optics.fresnel_lens import (
    FACET,
    FLAT,
    RIM,
    WALL,
    _fresnel_t,
    draft_wall_fraction,
    fresnel_lens_mesh,
    lens_shape,
    trace_lens,
)

F, N_PMMA, APERTURE = 300.0, 1.49, 100.0


@pytest.fixture(scope="module")
def pitch1():
    """Grooves away from the projector (default), pitch 1 mm, 256 segments."""
    return trace_lens(pitch_mm=1.0, segments=256, n_rays=60000, seed=1)


@pytest.mark.parametrize("side", ["exit", "entrance"])
def test_mesh_closed_and_outward(side):
    m = fresnel_lens_mesh(pitch_mm=3.0, segments=48, groove_side=side)
    assert m.is_watertight and m.is_winding_consistent
    md, s = m.metadata, (1 if side == "exit" else -1)
    # volume: base slab + one triangular tooth section per zone, swept around the axis
    # (the 48-gon's area is N·sin(2π/N)/(2π) of the circle's)
    e, d = md["zone_edges_mm"], md["depth_mm"]
    w = np.diff(e)
    v = math.pi * e[-1] ** 2 * 2.0 + np.sum(2 * math.pi * (e[:-1] + w / 3) * w * d / 2)
    assert m.volume > 0
    assert m.volume == pytest.approx(v * 48 * math.sin(2 * math.pi / 48) / (2 * math.pi), rel=2e-3)
    # every face's normal points out of the solid: facets to the grooved side and outward,
    # walls toward the axis, rim away from it, flat face to the other side
    n, c = np.asarray(m.face_normals), np.asarray(m.triangles_center)
    radial = np.einsum("ij,ij->i", n[:, :2], c[:, :2] / np.linalg.norm(c[:, :2], axis=1)[:, None])
    k = md["face_kind"]
    assert np.all(s * n[k == FACET, 2] > 0) and np.all(radial[k == FACET] > -1e-9)
    assert np.all(radial[k == WALL] < -0.99) and np.all(radial[k == RIM] > 0.99)
    assert np.all(s * n[k == FLAT, 2] < -0.999)
    # facets (the centre one a fan), walls, rim, flat fan: 4 triangles per zone and segment
    assert len(m.faces) == 4 * len(w) * 48


def test_lens_shape_is_a_dielectric_mesh():
    from catadioptric.simulator.runtime import mi
    mesh = fresnel_lens_mesh(pitch_mm=5.0, segments=32)
    shape = lens_shape(mesh)
    assert shape.face_count() == len(mesh.faces) and not shape.has_vertex_normals()
    assert mi.traverse(shape.bsdf())["eta"] == pytest.approx(N_PMMA)
    # Mitsuba's named PMMA index ('acrylic glass', against 'air') is the 1.49 used here
    named = mi.load_dict({"type": "dielectric", "int_ior": "acrylic glass", "ext_ior": "air"})
    assert mi.traverse(named)["eta"] * 1.000277 == pytest.approx(N_PMMA, abs=1e-3)
    with pytest.raises(ValueError, match="not both"):
        lens_shape(mesh, pitch_mm=2.0)


def test_pitch_error_as_derived(pitch1):
    s, ok = pitch1["summary"], pitch1["intended"]
    p = 1.0
    # Meridional: a flat facet deviates by a constant angle while the ray angle grows as r/f, so
    # a ray at r through the facet designed for its centre r_c leaves at ε ≈ (r − r_c)/f; r is
    # uniform over the facet ⇒ |ε| uniform on [0, p/2f]: median p/(4f), max p/(2f) (off axis
    # ∂θ_out/∂θ_in grows to ≈ 1.09 at r = 100 mm: max ≤ 1.2·p/(2f)).
    m_r = math.degrees(p / (4 * F))
    assert 0.9 * m_r < s["median_meridional_deg"] < 1.1 * m_r
    assert np.nanmax(np.abs(pitch1["meridional_deg"][ok])) < 1.2 * math.degrees(p / (2 * F))
    # Sagittal: each of the N planar quads carries the cone normal of its centre azimuth; a ray
    # δφ away meets the prism rotated by δφ and gains ε_t ≈ sin θ·δφ, |δφ| uniform on [0, π/N],
    # sin θ = r/√(r² + f²) with r area-uniform on the aperture.
    rng = np.random.default_rng(0)
    r = APERTURE * np.sqrt(rng.uniform(size=200000))
    m_t = math.degrees(np.median(r / np.hypot(r, F) * rng.uniform(0, math.pi / 256, r.size)))
    assert s["median_sagittal_deg"] == pytest.approx(m_t, rel=0.1)
    # the two are orthogonal components: max(m_r, m_t) ≤ median total ≤ m_r + m_t
    assert max(m_r, m_t) < s["median_error_deg"] < 1.1 * (m_r + m_t)


def test_error_linear_in_pitch_and_in_one_over_segments(pitch1):
    coarse = trace_lens(pitch_mm=4.0, segments=64, n_rays=20000, seed=1)["summary"]
    ratio = coarse["median_meridional_deg"] / pitch1["summary"]["median_meridional_deg"]
    assert ratio == pytest.approx(4.0, rel=0.05)  # pitch 4 mm vs 1 mm
    ratio = coarse["median_sagittal_deg"] / pitch1["summary"]["median_sagittal_deg"]
    assert ratio == pytest.approx(4.0, rel=0.05)  # 64 vs 256 segments


def test_lost_fraction_is_the_draft_wall_fraction(pitch1):
    # grooves away from P: only rays leaving a facet within ≈ ε·d of its valley (outward error
    # ε ≈ p/2f, wall depth d = p·tan α) meet the next wall: ≈ tan α·p/(2f) ≈ 0.1 % at p = 1 mm
    lost, expect = pitch1["summary"]["lost_fraction"], draft_wall_fraction(pitch1["mesh"])
    assert 5e-4 < expect < 2e-3 and lost == pytest.approx(expect, rel=0.25)
    # grooves toward P: every ray crossing a wall's plane between valley and tip is lost,
    # ≈ tan α·tan θ ≈ (r/f)²/(n−1) locally ⇒ ≈ R²/(2f²(n−1)) = 11 % over the aperture
    r = trace_lens(pitch_mm=2.0, segments=64, n_rays=40000, seed=2, groove_side="entrance")
    expect = draft_wall_fraction(r["mesh"])
    assert expect == pytest.approx(APERTURE ** 2 / (2 * F ** 2 * (N_PMMA - 1)), rel=0.15)
    assert r["summary"]["lost_fraction"] == pytest.approx(expect, rel=0.03)
    assert np.mean(r["path"][~r["intended"], 0] == WALL) > 0.98  # lost: met a wall first


def test_fresnel_transmittance(pitch1):
    from catadioptric.simulator.runtime import mi
    cos_i = np.linspace(0.05, 1.0, 7)
    for eta in (1 / N_PMMA, N_PMMA):  # the tracer's formula is Mitsuba's (unpolarised)
        ours = _fresnel_t(cos_i, 1 / eta)[0]
        theirs = 1 - np.array(mi.fresnel(mi.Float(cos_i), mi.Float(eta))[0])
        np.testing.assert_allclose(ours, theirs, atol=2e-6)
    t = pitch1["summary"]["transmittance_vs_radius"]["mean"]
    t0 = (1 - ((N_PMMA - 1) / (N_PMMA + 1)) ** 2) ** 2  # two interfaces at normal incidence
    assert t0 == pytest.approx(0.9241, abs=1e-4)
    assert t[0] == pytest.approx(t0, rel=1e-3)  # r < 10 mm: within 4° of normal incidence
    assert np.all(np.diff(t) <= 1e-5) and 0.915 < t[-1] < t[0]  # slowly falling toward the rim


def test_bad_parameters():
    with pytest.raises(ValueError, match="pitch_mm must be a positive"):
        fresnel_lens_mesh(pitch_mm=0.0)
    with pytest.raises(ValueError, match="must not exceed radius_mm"):
        fresnel_lens_mesh(pitch_mm=200.0)
    with pytest.raises(ValueError, match="smaller than focal_length_mm"):
        fresnel_lens_mesh(focal_length_mm=50.0)
    with pytest.raises(ValueError, match="ior"):
        fresnel_lens_mesh(ior=1.0)
    with pytest.raises(ValueError, match="segments"):
        fresnel_lens_mesh(segments=4)
    with pytest.raises(ValueError, match="groove_side"):
        fresnel_lens_mesh(groove_side="both")
    with pytest.raises(ValueError, match="thickness_mm"):
        fresnel_lens_mesh(thickness_mm=-1)
    with pytest.raises(ValueError, match="aperture_mm"):
        trace_lens(fresnel_lens_mesh(pitch_mm=5.0, segments=16, radius_mm=50.0), n_rays=10)
    with pytest.raises(ValueError, match="n_rays"):
        trace_lens(n_rays=0, pitch_mm=5.0)


@pytest.mark.parametrize("side", ["exit", "entrance"])
def test_design_rays_leave_along_the_axis(side):
    # the ray through each facet's centre, at a segment's centre azimuth, is collimated exactly
    # but for the second-order tessellation bias: the quad through the vertices on r_k, r_{k+1}
    # crosses mid-segment at r·cos(π/N), 1/cos(π/N) steeper than the cone (≈ 0.0014° at N=256)
    mesh = fresnel_lens_mesh(pitch_mm=2.0, segments=256, groove_side=side)
    r = F * np.tan(mesh.metadata["theta_design_rad"])
    r, phi = r[r <= APERTURE], math.pi / 256
    out = trace_lens(mesh, targets_mm=np.stack([r * math.cos(phi), r * math.sin(phi)], 1))
    assert out["intended"].all() and np.nanmax(out["error_deg"]) < 2e-3
