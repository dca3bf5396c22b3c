"""The device rung: projector → lens → rough mirror → object → camera, its calibration, and
its camera-side renderers against the light tracer.

Noise bounds: every comparison renders each side with two seeds; half the mean squared
difference of the two runs estimates a side's noise variance (per pixel, or of a region's
mean). Two renderers that agree in expectation differ by about √(σ²_a + σ²_b); the bounds
allow 4 standard deviations for single numbers and, for per-pixel RMS over ≥ 500 pixels,
the factor 1.25 of tests/test_reflectance_field.py (≈ 5 standard errors of an RMS estimate).
"""
import math

import numpy as np
import pytest

from catadioptric.scenes.pcb import PCB, PCBParams
from catadioptric.simulator.optics.calibration import Calibration
from catadioptric.simulator.optics.device import DeviceOptics, mirror_transfer
from catadioptric.simulator.optics.geometry import FLOAT32_EPS, DeviceGeometry
from catadioptric.simulator.rendering.integrators import DeviceFieldIntegrator
from catadioptric.simulator.optics.patterns import BasisPatterns, Pattern, basis_series, uniform_pattern
from catadioptric.simulator.rendering.render import OnePassRenderer, Renderer
from catadioptric.simulator.runtime import mi
from catadioptric.simulator.rendering.scene import DeviceScene
from catadioptric.device.checks import calibration_check, lit_side, probe_shapes, trace_projector_rays

GEOM = DeviceGeometry()
OPTICS = DeviceOptics()
BASIS = BasisPatterns.regular(GEOM)
#: The walk through the objects sampled by its BSDF alone (no object branch, no splits, no
#: vertex MIS): the walk over the mirror is a subset of its paths, sample for sample.
PLAIN_WALK = {"vertex_mis": False, "object_branch": False, "object_splits": 0}


def test_phi_through_projector_lens_and_mirror():
    """Rays from the projector through the ideal lens and off the mirror mesh.

    The lens's axial error is measured as atan2(|d_⊥|, d_z) of the float32 direction after
    the lens (float64 on the NumPy side). What float32 can resolve there: the lens computes
    the slope u' = d_xy/|d_z| − p_xy/f_L from terms of size ≤ u = r/f_L (r ≤ the rim
    radius), each with a few roundings of ε = 2⁻²⁴; the hit point p carries ≈ ε·(f_L + r),
    and the frame rotations into and out of the lens's local frame ≈ 2ε each. That sums to
    ≈ 12·ε·(1 + u); the bound allows 32·ε·(1 + u) (≈ 1.5e-4°), the same on CPUs with and
    without AVX-512 (whose rsqrt/rcp approximations differ by an ulp or two, which this
    measurement, unlike arccos(d_z), does not amplify). It stays far below the 1e-3° that
    "the ideal lens collimates" means."""
    r = trace_projector_rays(GEOM, OPTICS, n_rays=5000)
    assert r["hit_fraction"] == 1.0
    assert r["error_deg"].max() <= 0.05  # issue 3's bound
    u = GEOM.rim_radius_mm / OPTICS.lens_focal_length_mm
    float32_bound_deg = math.degrees(32 * FLOAT32_EPS * (1 + u))
    assert float32_bound_deg < 1e-3
    assert r["axial_error_deg"].max() <= float32_bound_deg
    assert r["miss_mm"].max() < 0.05


def test_optics_validation():
    with pytest.raises(ValueError, match="mirror_alpha"):
        DeviceOptics(mirror_alpha=2.0)
    with pytest.raises(ValueError, match="lens = 'plastic': must be one of"):
        DeviceOptics(lens="plastic")
    with pytest.raises(ValueError, match="lens_z_mm"):
        DeviceOptics(lens_z_mm=5.0)
    with pytest.raises(ValueError, match="does not cover"):
        DeviceOptics(lens_radius_mm=50.0).check(GEOM)
    with pytest.raises(ValueError, match="unknown device optics"):
        DeviceOptics.from_dict({"colour": 1})
    with pytest.raises(ValueError, match="rung"):
        DeviceScene({}, BASIS, geometry=GEOM, rung="telescope")


def test_transfer_is_the_ggx_peak():
    """K(θ) from Mitsuba's BSDF = F(θ/2)·G₂/(4πα²·cos(θ/2)) at the specular peak
    (D(h = n) = 1/(πα²)). Dividing out the derived factors and Smith's G₁² leaves the
    Fresnel reflectance of aluminium, which varies by < 2 % between 7° and 45° incidence."""
    th = np.radians(np.linspace(GEOM.theta_min_deg, 89.0, 12))
    for a in (0.1, 0.45):
        k = mirror_transfer(GEOM, DeviceOptics(mirror_alpha=a), th)
        t = np.tan(th / 2)
        g1 = 2 / (1 + np.sqrt(1 + a * a * t * t))
        fres = k * 4 * math.pi * a * a * np.cos(th / 2) / g1 ** 2
        assert 0.85 < fres.min() and fres.max() < 0.95
        assert fres.max() / fres.min() < 1.02
    cal = Calibration.derive(GEOM, OPTICS)
    # c(θ)·K(θ) is the same radiance for every θ (what the calibration is for), and the
    # projector never has to exceed its range
    np.testing.assert_allclose(cal.factor * cal.transfer * cal.beam_irradiance, 1.0,
                               rtol=1e-6)
    assert cal.factor.min() > 0.6
    assert np.all(np.diff(cal.factor) < 0)  # K grows with θ (≈ 1/cos(θ/2))
    assert cal.factor_at(GEOM.theta_max) == pytest.approx(cal.factor[-1])
    back = Calibration.from_dict(cal.to_dict())
    np.testing.assert_allclose(back.factor_at(1.0), cal.factor_at(1.0), rtol=1e-5)


@pytest.mark.parametrize("method", ["camera", "ptracer"])
def test_orientation_cap_at_phi0_lights_from_plus_x(method):
    """A probe tilted 30° toward +x: the outer-ring cap nearest φ = 0 lights it, the one
    nearest φ = 180° (θ + 30° > 90°) reaches only its back (single scatter: the mirror's
    interreflection would light it a little from elsewhere)."""
    r = lit_side(GEOM, DeviceOptics(mirror_bounces=1), BASIS, method=method,
                 spp=64 if method == "camera" else 4096)
    assert r["phi0_cap"]["phi_deg"] < 20 and 160 < r["phi180_cap"]["phi_deg"] < 200
    assert r["phi0"] > 0.005 and r["phi180"] < 0.05 * r["phi0"]


def test_calibrated_device_equals_distant_at_F():
    """Radiance of a Lambertian probe at F under calibrated caps on every ring, against the
    distant rung's closed form ρ/π·∫cos θ dω (issue 3 asks for ≤ 5 %).

    Bound = noise + deterministic discretisation. Noise: 16 seeds give each cap's standard
    error (15 degrees of freedom, P(|t| > 4.5) ≈ 4e-4 per cap; SE 0.006–0.08 %).
    Discretisation, each part ≤ 1.5e-4: the mirror mesh moves Φ by ≤ 0.0015° (2.6e-5 rad;
    ×tan θ ≤ 6 on the outer ring); the 0.25 mm probe sits ≤ 0.25 mm from F where the field
    falls by ≈ 2.2e-3·r² (field chart at α = 0.2: ≤ 1.4e-4); the projector raster's cap coverage is
    removed by comparing with the raster's own irradiance (``relative_difference_vs_raster``,
    its difference to the closed form, ≤ 0.05 %, checked separately). Allowance: 5e-4, a
    hundredth of the requirement; measured residuals are ≤ 0.04 %."""
    caps = [0, 3, 8, 15, 22, 31, 40, 50]
    c = calibration_check(GEOM, OPTICS, BASIS, method="camera", spp=16, caps=caps,
                          seeds=range(1, 17), probe_radius_mm=0.25, mirror_scatters=1)
    se = np.array(c["se"])
    assert c["se_pooled"] < 0.002
    diff = np.abs(np.array(c["relative_difference_vs_raster"]))
    assert np.all(diff <= 4.5 * se + 5e-4), (diff, se)
    assert np.all(np.abs(c["raster_vs_closed_form"]) <= 5e-4)
    assert c["max_abs_relative_difference"] <= 0.05
    # without the calibration the outer ring would be ≈ K(80.7°)/K(θ_min) − 1 ≈ +30 % off
    flat = Calibration.derive(GEOM, OPTICS)
    flat.factor = np.ones_like(flat.factor)
    u = calibration_check(GEOM, OPTICS, BASIS, method="camera", spp=16, caps=[50],
                          calibration=flat, mirror_scatters=1)
    assert u["relative_difference"][0] > 0.2


@pytest.fixture(scope="module")
def probe_renders():
    """A 12 mm Lambertian probe (below the hole radius: it casts no shadow on the beam): the
    light tracer (spp 1024 paths per pixel, 16² px over a 24 mm field) and the camera-side
    renderer with the same transport (3 scattering events: mirror interreflection and
    object → mirror → object included, ``object_interreflection``), 8 seeds each, under the
    uniform pattern and three caps. The probe is large because the rough mirror spreads the
    beam at F: on a 6 mm probe (field 12 mm) the light tracer needed 4× the paths for no
    smaller standard errors (spp 4096: 31 s against 10 s, AMD EPYC). Left out, object → mirror → object makes the camera
    side 2.1–2.6 % darker than the light tracer here (18–67 SE), which this test detects."""
    scene = DeviceScene(probe_shapes(12.0), BASIS, geometry=GEOM, resolution=16, field_mm=24.0)
    pats = [uniform_pattern()] + [basis_series(BASIS)[j] for j in (0, 22, 50)]
    pts = scene.pixel_points(1)[:, :, 0, :]
    inside = np.hypot(pts[..., 0], pts[..., 1]) + math.sqrt(0.5) * 24.0 / 16 <= 12.0
    seeds = range(1, 9)
    light = np.array([[Renderer(scene, spp=1024, seed=s).render_one(p)[inside].mean()
                       for p in pats] for s in seeds])
    cam = np.array([[Renderer(scene, spp=128, seed=s, emitter_samples=2, method="camera_side",
                              object_interreflection=True)
                     .render_one(p)[inside].mean() for p in pats] for s in seeds])
    return pats, light, cam


def test_camera_side_equals_light_tracer(probe_renders):
    """Per pattern, the two means agree within 4.5 standard errors (from the 8 seeds of each
    side: 7 degrees of freedom, P(|t| > 4.5) ≈ 3e-3 per pattern); the light tracer's noise
    differs between patterns (≈ 0.1–0.4 % per render at spp 1024), so nothing is pooled."""
    pats, light, cam = probe_renders
    n = light.shape[0]
    se = np.sqrt(light.var(0, ddof=1) / n + cam.var(0, ddof=1) / n)
    diff = light.mean(0) - cam.mean(0)
    rel_se = se / cam.mean(0)
    assert np.all(rel_se < 0.01), rel_se
    assert np.all(np.abs(diff) <= 4.5 * se), (diff / cam.mean(0), rel_se)


def test_interreflection_within_the_calibration_tolerance():
    """The rough concave mirror re-scatters its own light onto the object from other
    directions (crosstalk, which no per-direction calibration removes). With the default
    3 scattering events at α = 0.2, the calibrated outer-ring cap — the worst case, its own
    irradiance has cos θ = 0.16 — stays within issue 3's 5 % of the distant rung including
    3 SE of noise (8 seeds); with a single scatter it is back within the calibration's
    accuracy, and at α = 0.45 the same cap gains > 15 % (28 % measured), so the test can
    tell."""
    kw = dict(method="camera", spp=16, caps=[50], seeds=range(1, 9))
    full = calibration_check(GEOM, OPTICS, BASIS, **kw)
    single = calibration_check(GEOM, OPTICS, BASIS, mirror_scatters=1, **kw)
    d, se = full["relative_difference"][0], full["se"][0]
    assert se < 0.005
    assert d > 4 * se  # the interreflection is there and measured
    assert abs(d) + 3 * se <= 0.05, (d, se)
    assert abs(single["relative_difference"][0]) <= 4.5 * single["se"][0] + 5e-4
    rough = calibration_check(GEOM, DeviceOptics(mirror_alpha=0.45), BASIS,
                              **dict(kw, seeds=(1, 2)))
    assert rough["relative_difference"][0] > 0.15


def test_collimated_rung_equals_device():
    """directionalarea in the lens plane = projector + ideal lens (mean over the probe,
    uniform pattern: ``directionalarea`` samples its area uniformly, so a small cap would
    leave almost all its light paths dark; on a 6 mm probe the same standard error took 8× the
    paths: the rough mirror spreads the beam at F). Four
    seeds per rung give the standard errors."""
    out = {}
    for rung in ("device", "collimated"):
        scene = DeviceScene(probe_shapes(12.0), BASIS, geometry=GEOM, rung=rung, resolution=8,
                            field_mm=24.0)
        out[rung] = np.array([Renderer(scene, spp=4096, seed=s).render_one(
            uniform_pattern()).mean() for s in range(1, 5)])
    d, c = out["device"], out["collimated"]
    se = math.sqrt(d.var(ddof=1) / d.size + c.var(ddof=1) / c.size)
    # 0.26 M light paths per render: SE ≈ 0.4 % (measured)
    assert se < 0.015 * d.mean()
    assert abs(d.mean() - c.mean()) <= 4 * se, (d, c)


@pytest.fixture(scope="module")
def pcb_renders():
    basis = BasisPatterns.regular(GEOM, m=12, delta_deg=25)
    pcb = PCB(PCBParams(texture_res=128))
    scene = DeviceScene(pcb.mitsuba_shapes(), basis, geometry=GEOM, resolution=32)
    mask = pcb.pixel_labels(scene.pixel_points(8)) >= 0
    caps = [0, 5, 11]
    one = [OnePassRenderer(scene, spp=256, seed=s).render_basis()[caps] for s in (1, 2)]
    per = [Renderer(scene, spp=64, seed=s, emitter_samples=4, method="camera_side")
           .render([basis_series(basis)[j] for j in caps]) for s in (1, 2)]
    return mask, one, per


@pytest.mark.parametrize("i", range(3))
def test_device_one_pass_equals_per_pattern(pcb_renders, i):
    """Continuous caps through Φ (one pass) = the projector raster sampled per pattern."""
    mask, one, per = pcb_renders
    a1, a2, b1, b2 = (x[i][mask] for x in (one[0], one[1], per[0], per[1]))
    var_a = np.mean((a1 - a2) ** 2) / 2
    var_b = np.mean((b1 - b2) ** 2) / 2
    bound = 1.25 * np.sqrt(var_a + var_b)
    assert np.sqrt(np.mean((a1 - b1) ** 2)) <= bound
    assert a1.std() > 3 * bound
    assert abs(a1.mean() - b1.mean()) <= 4 * np.sqrt((var_a + var_b) / a1.size)


def test_per_pattern_walk_in_a_pass_of_its_own(pcb_renders):
    """walk_rate (default 4): the walk's vertices at spp/4 in a pass of their own, added to
    the object point's connection at spp = both in one pass (walk_rate 1), in expectation:
    per cap, means within 4 standard errors (two seeds each); on the outer ring, where the
    mirror's own interreflection is largest (up to 20 % of a cap). Bad values refused."""
    mask, one, per = pcb_renders
    basis = BasisPatterns.regular(GEOM, m=12, delta_deg=25)
    scene = DeviceScene(PCB(PCBParams(texture_res=128)).mitsuba_shapes(), basis,
                        geometry=GEOM, resolution=32)
    caps = [basis_series(basis)[j] for j in (0, 5, 11)]
    one_pass = [Renderer(scene, spp=64, seed=s, emitter_samples=4, method="camera_side",
                         walk_rate=1).render(caps) for s in (1, 2)]
    for i in range(3):
        a1, a2 = (x[i][mask] for x in one_pass)
        b1, b2 = (x[i][mask] for x in per)  # the default: walk_rate 4
        var = (np.mean((a1 - a2) ** 2) + np.mean((b1 - b2) ** 2)) / 2
        assert abs(a1.mean() + a2.mean() - b1.mean() - b2.mean()) / 2 <= 4 * np.sqrt(
            var / 2 / a1.size), i
        assert not np.array_equal(a1, b1)  # two estimators, not one
    for bad in (0, 1.5, True):
        with pytest.raises(ValueError, match="walk_rate"):
            Renderer(scene, spp=4, method="camera_side", walk_rate=bad)
    with pytest.raises(ValueError, match="walk_rate applies"):
        Renderer(scene, spp=4, walk_rate=4)  # the light tracer


def test_device_field_plugin_from_a_dictionary():
    """``device_field`` is configured from its props alone: the geometry and basis as
    parameters, the mirror found by id, the calibration derived from the mirror's own BSDF
    when none is given — and then equal to the scene's calibration (same images, bit for
    bit). Bad parameters and scenes are refused with errors that name them."""
    from catadioptric.simulator.rendering.integrators.props import basis_props
    scene = DeviceScene(probe_shapes(4.0), BASIS, geometry=GEOM, resolution=4, field_mm=4.0)
    given = mi.load_dict({"type": "device_field", **basis_props(BASIS),
                          **scene.light.integrator_props()})
    derived = mi.load_dict({"type": "device_field", **basis_props(BASIS),
                            "mirror_scatters": OPTICS.mirror_bounces})
    assert given.aov_names()[:2] == ["basis_000", "basis_001"]
    t = np.array(mi.render(scene.scene, integrator=given, spp=4, seed=1))
    assert t.shape == (4, 4, BASIS.m) and np.all(t >= 0) and t.sum() > 0
    np.testing.assert_array_equal(t, np.array(mi.render(scene.scene, integrator=derived,
                                                        spp=4, seed=1)))
    with pytest.raises(Exception, match="mirror_scatters"):
        mi.load_dict({"type": "device_field", "mirror_scatters": 0})
    with pytest.raises(Exception, match="unknown parameter"):
        mi.load_dict({"type": "device_field", "focal_lenght_mm": 50.0})
    with pytest.raises(Exception, match="direct = false needs mirror_scatters >= 2"):
        mi.load_dict({"type": "device_field", "direct": False, "mirror_scatters": 1})
    other = mi.load_dict({"type": "device_field", "mirror": "nothing"})
    with pytest.raises(ValueError, match="nothing"):
        other.render(scene.scene, seed=0, spp=1)
    with pytest.raises(ValueError, match="direct"):
        Renderer(DeviceScene(probe_shapes(4.0), BASIS, geometry=GEOM, resolution=4,
                             max_depth=3), method="camera_side")
    with pytest.raises(ValueError, match="zero everywhere"):
        scene.set_pattern(Pattern("none", np.zeros(BASIS.m)))
    assert isinstance(given, DeviceFieldIntegrator)


def test_the_objects_extent_leaves_out_the_lens_by_its_id():
    """The object branch aims at the objects' extent: the bounding box of every shape but
    the mirror, the lens and emitters. The lens is found by the ``lens`` parameter's id, so
    a scene that names its lens otherwise says so; left at ``lens`` there, the lens's disk
    (50 mm) would be taken for an object. The oracle: the object's own bounding box."""
    scene = mi.load_dict({
        "type": "scene",
        "mirror": {"type": "rectangle", "to_world": mi.ScalarTransform4f().translate(
            [0, 0, 30]) @ mi.ScalarTransform4f().scale(60)},
        "fresnel": {"type": "disk", "to_world": mi.ScalarTransform4f().translate(
            [0, 0, -20]) @ mi.ScalarTransform4f().scale(50)},
        "part": {"type": "cube", "to_world": mi.ScalarTransform4f().translate([1, -2, 0])
                 @ mi.ScalarTransform4f().scale([3, 4, 0.5])}})
    part = next(sh for sh in scene.shapes() if sh.id() == "part").bbox()
    named = mi.load_dict({"type": "device_field", "lens": "fresnel"}).region_of(scene)
    np.testing.assert_allclose(named, (part.min.x, part.max.x, part.min.y, part.max.y,
                                       part.max.z), atol=1e-5)
    unnamed = mi.load_dict({"type": "device_field"}).region_of(scene)
    assert unnamed[0] == pytest.approx(-50, abs=1e-3) and unnamed[3] == pytest.approx(
        50, abs=1e-3)
    with pytest.raises(Exception, match="lens and mirror name the same shape"):
        mi.load_dict({"type": "device_field", "lens": "mirror"})


@pytest.mark.parametrize("sampler, extra", [
    ("multijitter", {}),
    ("independent", {"cap_samples": 2, "cap_group": 7, "lane_caps": 3}),
    ("multijitter", {"mirror_scatters": 3, "object_interreflection": True, "cap_group": 5,
                     "block_samples": 300, "lane_caps": 1}),
    ("multijitter", {"direct": False, "mirror_scatters": 2, "cap_samples": 2,
                     "lane_caps": 4})])
def test_wide_caps_are_the_list_of_caps_bit_for_bit(sampler, extra):
    """``wide = true`` (each group of caps one kernel of a lane per camera sample and
    ``lane_caps`` caps, traced once) against the list path (``wide = false``: the
    connection traced once per cap), an independent implementation of the same estimator:
    every lane draws what the list path draws for its caps, so the images are the same
    bits — for both samplers, walks over the mirror and the objects, the walk alone,
    several points per cap, groups and lanes that do not divide m, blocks that end inside
    a pixel row."""
    from catadioptric.simulator.rendering.integrators.props import basis_props
    scene = DeviceScene(probe_shapes(4.0), BASIS, geometry=GEOM, resolution=8, field_mm=4.0,
                        sampler=sampler)
    kw = {**basis_props(BASIS), **scene.light.integrator_props(), "mirror_scatters": 2,
          **extra}
    img = {w: np.array(mi.render(scene.scene, integrator=mi.load_dict(
        {"type": "device_field", **kw, "wide": w}), spp=6, seed=3)) for w in (False, True)}
    assert img[True].sum() > 0 and np.count_nonzero(img[True]) > img[True].size // 4
    np.testing.assert_array_equal(img[True], img[False])


def test_analytic_mirror_connection_equals_the_traced_one():
    """``mirror_connection = "analytic"`` (the default: R and its normal from eq. 3, the
    shadow ray x → R and the beam's ray tested against every shape but the mirror) against
    ``"traced"`` (the ray x → R traced through the whole scene, whose first hit must be the
    mirror mesh and gives R and the mesh's shading frame). With the same seed both draw the
    same samples, so they differ only where the geometry does: the mesh's chords and
    interpolated normals against the paraboloid (measured ≤ 1e-4 of a cap's mean on the
    default board). The scene has a plate floating above half the probe, which shadows part
    of the mirror from it and blocks part of the beam, so the bound also covers the
    occlusion tests; without the plate the same caps differ by more than 10 % (the plate's
    shadow is in the images, not below the bound). Two scattering events, the walk through
    the objects too (``object_interreflection``): its vertices on the plate, the probe and
    the mirror are connected the same way."""
    from catadioptric.simulator.rendering.integrators.props import basis_props
    T = mi.ScalarTransform4f
    basis = BasisPatterns.regular(GEOM, m=12, delta_deg=25)
    plate = {"plate": {"type": "rectangle",
                       "to_world": T().translate([3.0, 0.0, 4.0]) @ T().scale([3.0, 6.0, 1.0]),
                       "bsdf": {"type": "diffuse"}}}
    images = {}
    for name, shapes, modes in (("plate", {**probe_shapes(6.0), **plate}, ("analytic", "traced")),
                                ("bare", probe_shapes(6.0), ("traced",))):
        scene = DeviceScene(shapes, basis, geometry=GEOM, resolution=12, field_mm=12.0)
        for mode in modes:
            integ = mi.load_dict({"type": "device_field", **basis_props(basis),
                                  **scene.light.integrator_props(), "mirror_scatters": 2,
                                  "mirror_connection": mode, "object_interreflection": True})
            images[name, mode] = np.array(mi.render(scene.scene, integrator=integ, spp=16,
                                                    seed=3), dtype=np.float64)
    a, t = images["plate", "analytic"], images["plate", "traced"]
    mean_a, mean_t = a.mean((0, 1)), t.mean((0, 1))
    assert np.all(mean_t > 0)
    np.testing.assert_allclose(mean_a, mean_t, rtol=1e-3)
    assert np.sqrt(np.mean((a - t) ** 2)) <= 1e-3 * np.sqrt(np.mean(t ** 2))
    bare = images["bare", "traced"].mean((0, 1))
    assert np.max(np.abs(bare / mean_t - 1)) > 0.1
    with pytest.raises(Exception, match="mirror_connection"):
        mi.load_dict({"type": "device_field", "mirror_connection": "magic"})


def test_a_mirror_built_with_another_focal_length_is_met_where_it_is():
    """``[device] true_focal_length_mm`` (the mirror as built, 2 % longer than the f that
    Φ, the caps and the calibration assume): the analytic connection (the paraboloid of
    ``mirror_focal_length_mm``, eq. 3) and the traced one (the ray traced to the mirror
    mesh built with the true f) agree as the nominal device's do (same samples; bound as
    above), and both differ from the nominal device by more than one gain could explain:
    the inner ring's caps by −2.2 %, the outer ring's by +3.9 % (measured; the caps' light
    arrives from other angles, so the images see the mismatch)."""
    from catadioptric.simulator.rendering.integrators.props import basis_props
    basis = BasisPatterns.regular(GEOM, m=12, delta_deg=25)
    built = DeviceGeometry(true_focal_length_mm=51.0)
    assert built.built().focal_length_mm == 51.0 and built.theta_min == GEOM.theta_min
    means = {}
    for name, geom, modes in (("built", built, ("analytic", "traced")),
                              ("nominal", GEOM, ("analytic",))):
        scene = DeviceScene(probe_shapes(6.0), basis, geometry=geom, resolution=12,
                            field_mm=12.0)
        for mode in modes:
            integ = mi.load_dict({"type": "device_field", **basis_props(basis),
                                  **scene.light.integrator_props(), "mirror_scatters": 1,
                                  "mirror_connection": mode})
            img = np.array(mi.render(scene.scene, integrator=integ, spp=16, seed=3),
                           dtype=np.float64)
            means[name, mode] = img.mean((0, 1))
    np.testing.assert_allclose(means["built", "analytic"], means["built", "traced"], rtol=1e-3)
    ratio = means["built", "analytic"] / means["nominal", "analytic"]
    assert ratio.max() - ratio.min() > 0.04, ratio  # not one gain: the rings differ
    with pytest.raises(ValueError, match="true_focal_length_mm"):
        DeviceGeometry(true_focal_length_mm=500.0)


#: The small basis of the wall tests.
WALL_BASIS = BasisPatterns.regular(GEOM, m=12, delta_deg=25)


def wall_beside_the_probe() -> dict:
    """A diffuse wall standing on the 6 mm probe's edge (x = 6.5 mm, z in [0, 4], facing
    −x, seen edge-on by the camera): light the object sends itself."""
    T = mi.ScalarTransform4f
    return {"wall": {"type": "rectangle",
                     "to_world": T().translate([6.5, 0.0, 2.0]) @ T().rotate([0, 1, 0], -90)
                     @ T().scale([2.0, 6.0, 1.0]),
                     "bsdf": {"type": "diffuse", "reflectance": 0.9}}}


def test_object_interreflection_is_the_walk_through_the_objects():
    """``object_interreflection = false`` (the default) keeps the walk on the mirror. With
    the same samples it equals the full walk bit for bit where the walk cannot reach an
    object (a flat probe alone: from it the walk meets the mirror or leaves), and beside a
    wall standing on the probe's edge (seen edge-on by the camera) it lacks exactly the light
    the wall sends on: a sum of non-negative terms, so never more, and measurably less."""
    from catadioptric.simulator.rendering.integrators.props import basis_props
    basis, wall = WALL_BASIS, wall_beside_the_probe()
    out = {}
    for name, shapes in (("bare", probe_shapes(6.0)), ("wall", {**probe_shapes(6.0), **wall})):
        scene = DeviceScene(shapes, basis, geometry=GEOM, resolution=12, field_mm=12.0)
        for oi in (False, True):
            integ = mi.load_dict({"type": "device_field", **basis_props(basis),
                                  **scene.light.integrator_props(), "mirror_scatters": 2,
                                  "object_interreflection": oi, **PLAIN_WALK})
            out[name, oi] = np.array(mi.render(scene.scene, integrator=integ, spp=16, seed=5),
                                     dtype=np.float64)
    np.testing.assert_array_equal(out["bare", False], out["bare", True])
    lost = out["wall", True] - out["wall", False]
    assert np.all(lost >= -1e-6 * out["wall", True].max()), lost.min()
    assert lost.sum() > 1e-3 * out["wall", True].sum(), lost.sum() / out["wall", True].sum()
    with pytest.raises(Exception, match="object_interreflection"):
        mi.load_dict({"type": "device_field", "object_interreflection": "false"})


def test_what_the_default_walk_leaves_out_on_the_default_board():
    """The approximation of the defaults (the walk on the mirror) against the full walk, on
    the default board and device (48², spp 64, two seeds): with the same samples the two
    differ by the object's own interreflection alone, which stays within the bounds the
    README states — ≤ 1 % of every class's mean, ≤ 5 % of any cap's (measured at 128²:
    0.70 / 0.10 / 0.04 % and 3.9 % at most, the substrate's outer ring) — each within 3 SE
    of the seed-to-seed spread; and it is there (> 0.2 % for the substrate), so the test can
    tell the options apart."""
    from catadioptric.scenes.pcb import LABELS
    pcb = PCB()
    scene = DeviceScene(pcb.mitsuba_shapes(), BASIS, geometry=GEOM, resolution=48)
    labels = scene.pixel_labels(pcb.shape_labels())
    full, mirror = (np.array([OnePassRenderer(scene, spp=64, seed=s, mirror_scatters=2,
                                              walk_rate=1, object_interreflection=o,
                                              walk_options=PLAIN_WALK)
                              .render_basis() for s in (1, 2)], dtype=np.float64)
                    for o in (True, False))
    d = full - mirror
    assert d.min() >= -1e-6 * full.max()
    shares = {}
    for k, name in enumerate(LABELS):
        sel = labels == k
        mean = full.mean(0)[:, sel].mean(1)  # per cap
        per_seed = d[:, :, sel].mean(2) / mean  # (seeds, caps)
        cap, se = per_seed.mean(0), per_seed.std(0, ddof=1) / np.sqrt(2)
        cls = d.mean(0)[:, sel].mean() / full.mean(0)[:, sel].mean()
        shares[name] = cls
        assert cls <= 0.01, (name, cls)
        assert np.all(cap - 3 * se <= 0.05), (name, cap.max())
    assert shares["substrate"] > 0.002, shares


def _walk_only(scene, seeds, spp, **options):
    """The walk's light alone (``direct = false``), 3 events through the objects: (seeds,
    m, H, W) float64 and the seconds of the last render."""
    import time
    from catadioptric.simulator.rendering.integrators.props import basis_props
    integ = mi.load_dict({"type": "device_field", **basis_props(scene.light.basis),
                          **scene.light.integrator_props(), "mirror_scatters": 3,
                          "object_interreflection": True, "direct": False, **options})
    out = []
    for s in seeds:
        t0 = time.perf_counter()
        out.append(np.moveaxis(np.array(integ.render_rows(scene.scene, seed=s, spp=spp),
                                        np.float64), -1, 0))
    return np.array(out), time.perf_counter() - t0


@pytest.mark.parametrize("options", [{}, {"vertex_mis": True}], ids=["default", "vertex_mis"])
def test_walk_sampling_through_the_objects_is_the_plain_walk_with_less_noise(options):
    """How the walk through the objects is sampled (``device_field``: the object branch
    toward the objects' extent from every mirror vertex, the split directions at the object
    point for the object's light on itself, the merge of each pair into one vertex, and
    optionally MIS at the vertices off the mirror) changes its noise, not its mean: on the
    default board (32², 3 events, the walk's light alone, spp 64, six seeds each) every
    class's walk light per ring of caps (θ = 26, 44, 62, 81°) equals the plain walk's (BSDF
    samples only, PLAIN_WALK) within 4 SE of the difference (SE from the six seeds'
    spread). Per cap the plain walk is too heavy-tailed for six seeds' SE: a cap's rare
    bright paths (a pad's wall) are missed by some seed sets, so that measured |z| reached
    3.9 over the 180 caps × classes with eight seeds, while per ring it stayed within 1.6.
    The per-pixel variance is lower for every class: measured 0.29 (substrate), 0.11
    (silver), 0.13 (gold) of the plain walk's at 64²; asserted ≤ 0.5 (silver and gold)
    and ≤ 0.7 (the substrate)."""
    from catadioptric.scenes.pcb import LABELS
    pcb = PCB()
    scene = DeviceScene(pcb.mitsuba_shapes(), BASIS, geometry=GEOM, resolution=32)
    labels = scene.pixel_labels(pcb.shape_labels())
    seeds = (1, 2, 3, 4, 5, 6)
    plain, _ = _walk_only(scene, seeds, 64, **PLAIN_WALK)
    new, _ = _walk_only(scene, seeds, 64, **options)
    ring = np.round(np.degrees(BASIS.theta)).astype(int)
    for k, name in enumerate(LABELS):
        sel = labels == k
        a, b = plain[:, :, sel].mean(2), new[:, :, sel].mean(2)  # (seeds, caps)
        for r in sorted(set(ring)):
            ra, rb = a[:, ring == r].sum(1), b[:, ring == r].sum(1)
            se = np.sqrt((ra.var(ddof=1) + rb.var(ddof=1)) / len(seeds))
            assert abs(rb.mean() - ra.mean()) <= 4 * se, (name, r, ra.mean(), rb.mean(), se)
        ratio = new[:, :, sel].var(0, ddof=1).mean() / plain[:, :, sel].var(0, ddof=1).mean()
        assert ratio <= (0.7 if name == "substrate" else 0.5), (name, ratio)


def test_object_splits_find_the_light_a_wall_sends():
    """The split directions at the object point (``object_splits``) estimate the light the
    object sends itself directly: beside a wall standing on the probe's edge (as in
    :func:`test_object_interreflection_is_the_walk_through_the_objects`) the walk's light
    with 8 splits equals the plain walk's within 4 SE (4 seeds, 12², spp 32, 2 events, over
    the probe's pixels per cap), and its variance is lower (the wall, seen at grazing
    angles, is what a single BSDF sample rarely meets)."""
    basis, wall = WALL_BASIS, wall_beside_the_probe()
    scene = DeviceScene({**probe_shapes(6.0), **wall}, basis, geometry=GEOM, resolution=12,
                        field_mm=12.0)
    seeds = (1, 2, 3, 4)
    from catadioptric.simulator.rendering.integrators.props import basis_props
    out = {}
    for name, opts in (("plain", PLAIN_WALK), ("split", {"object_splits": 8})):
        integ = mi.load_dict({"type": "device_field", **basis_props(basis),
                              **scene.light.integrator_props(), "mirror_scatters": 2,
                              "object_interreflection": True, "direct": False, **opts})
        out[name] = np.array([np.array(integ.render_rows(scene.scene, seed=s, spp=32),
                                       np.float64) for s in seeds])
    a, b = out["plain"].mean((1, 2)), out["split"].mean((1, 2))  # (seeds, caps)
    se = np.sqrt(a.var(0, ddof=1) / 4 + b.var(0, ddof=1) / 4)
    assert np.all(np.abs(a.mean(0) - b.mean(0)) <= 4 * se + 1e-4 * a.mean()), (a.mean(0),
                                                                                b.mean(0), se)
    assert out["split"].var(0, ddof=1).mean() < 0.7 * out["plain"].var(0, ddof=1).mean()


def light_tracer_order_bound(spp: int, pixels: int, depth: int) -> float:
    """Relative bound on how much two light-tracer renders of one job may differ.

    ``ptracer`` splats every light path's contributions into the film with atomic float32
    additions, so the order of the terms of a pixel's sum depends on thread timing (it is
    bit-identical only when the threads happen to interleave alike). A sum of N terms
    x_i ≥ 0 computed in any order lies within γ_{N−1}·Σx_i of the exact sum
    (γ_k = k·u/(1 − k·u), u = 2⁻²⁴; Higham, *Accuracy and Stability of Numerical
    Algorithms*, §4.2), so two orders differ by at most 2γ_{N−1} of the value; the film
    sums a weight channel the same way, hence 4γ. N is at most the number of light paths
    (spp × pixels) times the splats per path (≤ depth)."""
    n = spp * pixels * depth
    u = 2.0 ** -24
    return 4 * n * u / (1 - n * u)


def test_traverse_updates_are_stateless():
    """The projector image changes through mi.traverse: rendering p, then q, then p again
    gives p's image again, and q's differs. Light tracing is not bit-reproducible (atomic
    splatting), so "again" means within :func:`light_tracer_order_bound` of float
    accumulation (≈ 2 % here; measured differences are 0 or ≈ 1e-7 relative), while q is
    a different cap and differs by O(1)."""
    p, q = basis_series(BASIS)[5], basis_series(BASIS)[30]
    a = DeviceScene(probe_shapes(4.0), BASIS, geometry=GEOM, resolution=8, field_mm=8.0)
    imgs = []
    for pat in (p, q, p):
        a.set_pattern(pat)
        imgs.append(np.array(mi.render(a.scene, spp=256, seed=3), dtype=np.float64))
    bound = light_tracer_order_bound(256, 64, a.light_path_depth)
    assert bound < 0.05
    np.testing.assert_array_less(np.abs(imgs[0] - imgs[2]),
                                 bound * np.maximum(imgs[0], imgs[2]) + 1e-30)
    rel = np.abs(imgs[0] - imgs[1]).sum() / imgs[0].sum()
    assert rel > 20 * bound, rel


def test_device_optical_score_against_the_light_tracer():
    """The device rung's optical = image-space check once through the light tracer, whose
    code shares nothing with the camera-side transport: the FDA pair of a two-material
    target, fitted on the camera-side one-pass series, rendered with ``ptracer`` through
    projector, lens and mirror (3 scattering events), combined s⁺g(L⁺) − s⁻g(L⁻), equals
    G·w within the bound from two renders of each side (catadioptric.features.optical.optical_check);
    the same combination with the negative part's scale 20 % off does not (power). The
    target fills a 24 mm field: the rough mirror spreads the beam at F, and a 16 mm field
    needed 2× the paths for no smaller a bound (spp 16384: 18 s against 10 s, AMD EPYC)."""
    from catadioptric.features import FDA
    from catadioptric.features.optical import optical_check, pattern_pairs
    T = mi.ScalarTransform4f
    shapes = {"left": {"type": "rectangle",
                       "to_world": T().translate([-6, 0, 0]) @ T().scale([6, 12, 1]),
                       "bsdf": {"type": "roughplastic", "alpha": 0.3,
                                "diffuse_reflectance": 0.4}},
              "right": {"type": "rectangle",
                        "to_world": T().translate([6, 0, 0]) @ T().scale([6, 12, 1]),
                        "bsdf": {"type": "roughconductor", "material": "Al", "alpha": 0.4}}}
    basis = BasisPatterns.regular(GEOM, m=12, delta_deg=25)
    scene = DeviceScene(shapes, basis, geometry=GEOM, resolution=16, field_mm=24.0)
    lab = scene.pixel_labels({"left": 0, "right": 1})
    mask = lab >= 0
    # 224 px: the field's corners lie beyond what the camera sees through the hole
    assert mask.sum() >= 200
    G = [OnePassRenderer(scene, spp=1024, seed=s, object_interreflection=True)
         .render_basis().reshape(12, -1).T for s in (1, 2)]  # the light tracer's transport
    fda = FDA(shrinkage=0.3).fit(0.5 * (G[0] + G[1]), lab.ravel())
    pair = pattern_pairs(fda.loadings_, basis, prefix="f")[0]
    assert pair.n_images == 2
    parts = [Renderer(scene, spp=8192, seed=s).render(pair.patterns) for s in (3, 4)]
    dig = [(g @ pair.weights).reshape(16, 16) for g in G]

    def combine(imgs, neg_scale=1.0):
        return pair.scale_pos * imgs[0] - neg_scale * pair.scale_neg * imgs[1]
    c = optical_check(combine(parts[0]), combine(parts[1]), dig[0], dig[1], mask)
    assert c["passed"], c
    assert c["bound"] < 0.1  # the check is informative: the noise is small against the score
    wrong = optical_check(combine(parts[0], 1.2), combine(parts[1], 1.2), dig[0], dig[1], mask)
    assert not wrong["passed"], wrong


def test_the_analytic_connection_leaves_the_scene_s_shape_ids_alone():
    """The analytic connection traces against a scene of every shape but the mirror, built
    from the scene's own shapes; loading it must not rename them (Mitsuba names a dict's
    objects by their keys): the ids that pixel labels and the object branch's extent are
    found by stay as they were after a render."""
    pcb = PCB()
    scene = DeviceScene(pcb.mitsuba_shapes(), BasisPatterns.regular(GEOM, m=4, delta_deg=30),
                        geometry=GEOM, resolution=8)
    before = sorted(s.id() for s in scene.scene.shapes())
    OnePassRenderer(scene, spp=2, seed=1, mirror_scatters=3,
                    object_interreflection=True).render_basis()
    assert sorted(s.id() for s in scene.scene.shapes()) == before
    assert "lens" in before and "mirror" in before


def test_the_full_transport_is_within_one_percent_of_five_events_per_ring():
    """The bound docs/device-rung.md states ("How many events, per cap"), at a size the
    suite affords: on the default board (32², spp 128, four seeds each) the full transport
    at 4 events (the walk through the objects) is within max(1 %, 4 SE) of 5 events on every
    ring of caps (θ = 26, 44, 62, 81°) of every class (measured within 0.25 % at 32²–96²;
    per cap, `benchmarks/transport_events.py` finds every cap within max(2 %, 3 SE)), while
    the commands' default (2 events, the walk on the mirror) misses silver's two outer rings
    by more than 4 % (measured 5–9 %), so that the test tells the transports apart. Per
    ring, not per cap: with a few seeds a cap's SE is itself too uncertain (1–3 degrees of
    freedom) for a bound on 180 caps that never fails by chance."""
    from catadioptric.scenes.pcb import LABELS
    pcb = PCB()
    scene = DeviceScene(pcb.mitsuba_shapes(), BASIS, geometry=GEOM, resolution=32)
    labels = scene.pixel_labels(pcb.shape_labels())
    ring = np.round(np.degrees(BASIS.theta)).astype(int)
    rings = sorted(set(ring))
    seeds = (1, 2, 3, 4)

    def per_ring(**options):  # per class: (seeds, rings) sums of the class means per cap
        r = np.array([OnePassRenderer(scene, spp=128, seed=s, **options).render_basis()
                      for s in seeds], np.float64)
        return {name: np.stack([r[:, ring == q][:, :, labels == k].mean(2).sum(1)
                                for q in rings], 1) for k, name in enumerate(LABELS)}
    ref = per_ring(mirror_scatters=5, object_interreflection=True)
    full = per_ring(mirror_scatters=4, object_interreflection=True)
    default = per_ring(mirror_scatters=2)
    n = len(seeds)
    for name in LABELS:
        r, f = ref[name], full[name]
        m = r.mean(0)
        se = np.sqrt((r.var(0, ddof=1) + f.var(0, ddof=1)) / n) / m
        d = f.mean(0) / m - 1
        assert np.all(np.abs(d) <= np.maximum(0.01, 4 * se)), (name, d, se)
    d_default = default["silver"].mean(0) / ref["silver"].mean(0) - 1
    assert np.all(d_default[2:] < -0.04), d_default


def test_the_filtered_walk_keeps_each_caps_class_mean_and_lowers_the_noise(tmp_path):
    """``walk_filter = 2`` (the walk's pass averaged within each class over 5 × 5 px): with the same samples as the unfiltered full transport (4 events, the
    walk through the objects; default board, 32², 12 caps), every cap's class mean moves by
    at most 1 % (measured ≤ 0.5 % at 64², 60 caps; only the box's weighting at a class's
    edges moves it), the per-pixel noise between two seeds falls for every class (substrate: by more
    than 1.4×; its walk is most of its variance), and rendering in blocks of 5 rows gives
    the same bits as one block (the filter runs on the whole image), also when resumed
    from blocks on disk with one of them lost."""
    from catadioptric.scenes.pcb import LABELS
    pcb = PCB()
    basis = BasisPatterns.regular(GEOM, m=12, delta_deg=25)
    scene = DeviceScene(pcb.mitsuba_shapes(), basis, geometry=GEOM, resolution=32)
    labels = scene.pixel_labels(pcb.shape_labels())
    full = {"mirror_scatters": 4, "object_interreflection": True}

    def render(seed, **kw):
        return OnePassRenderer(scene, spp=64, seed=seed, **full, **kw).render_basis().astype(
            np.float64)
    plain = [render(s) for s in (1, 2)]
    filt = [render(s, walk_filter=2, labels=labels) for s in (1, 2)]
    assert np.array_equal(filt[0], render(1, walk_filter=2, labels=labels))
    blocks = OnePassRenderer(scene, spp=64, seed=1, walk_filter=2, labels=labels, **full)
    assert np.array_equal(blocks.render_basis(rows_per_part=5), filt[0].astype(np.float32))
    for k, name in enumerate(LABELS):
        sel = labels == k
        a, b = plain[0][:, sel].mean(1), filt[0][:, sel].mean(1)
        assert np.all(np.abs(b / a - 1) <= 0.01), (name, b / a - 1)
        noise_p = np.sqrt(np.mean((plain[0][:, sel] - plain[1][:, sel]) ** 2))
        noise_f = np.sqrt(np.mean((filt[0][:, sel] - filt[1][:, sel]) ** 2))
        assert noise_f < noise_p, name
        if name == "substrate":
            assert noise_p / noise_f > 1.4, (noise_p, noise_f)
    # resumed from blocks on disk (each holds the direct and the walk's images apart until
    # the filter runs): a lost block rendered again, the rest loaded, the same bits
    import os

    from catadioptric.simulator.files.series import SeriesParts
    folder = str(tmp_path / "parts")
    parts = SeriesParts(folder, {"test": "walk_filter"})
    first = blocks.render_basis(parts=parts, rows_per_part=8)
    os.remove(os.path.join(folder, "rows_00008_00016.npy"))
    again = OnePassRenderer(scene, spp=64, seed=1, walk_filter=2, labels=labels, **full)
    assert np.array_equal(again.render_basis(parts=SeriesParts(folder, {"test": "walk_filter"}),
                                             rows_per_part=8), first)
    assert np.array_equal(first, filt[0].astype(np.float32))
    with pytest.raises(ValueError, match="walk_filter"):
        OnePassRenderer(scene, spp=4, seed=1, walk_filter=2)
    with pytest.raises(ValueError, match="walk_filter"):
        OnePassRenderer(scene, spp=4, seed=1, mirror_scatters=1, walk_filter=2, labels=labels)


def test_a_pattern_rendered_with_the_walk_filtered_is_the_filtered_series_weighted():
    """The per-pattern renderer with ``walk_filter`` (what the commands' ± patterns and
    captures use by default): the filter is linear and the same for every pattern, so a
    pattern's image is G·w of the filtered series in expectation, pixel by pixel — also
    where the filter is biased (the foot of a wall, a class's edge). On the default board
    (24², 12 caps, 4 events through the objects) the image of a two-cap pattern against the
    filtered one-pass series weighted by it: the per-pixel RMS difference is within 1.25×
    the noise the two sides' seeds show (this file's bound), and the pattern's filtered
    render is less noisy than its unfiltered one. Bad input: no labels, or no walk pass."""
    pcb = PCB()
    basis = BasisPatterns.regular(GEOM, m=12, delta_deg=25)
    scene = DeviceScene(pcb.mitsuba_shapes(), basis, geometry=GEOM, resolution=24)
    labels = scene.pixel_labels(pcb.shape_labels())
    full = {"mirror_scatters": 4, "object_interreflection": True}
    w = np.zeros(12)
    w[[3, 8]] = (1.0, 0.5)
    pattern = Pattern("two", w)
    one = [np.tensordot(w, OnePassRenderer(scene, spp=256, seed=s, walk_filter=2,
                                           labels=labels, **full).render_basis(), 1)
           for s in (1, 2)]
    per = [Renderer(scene, spp=256, seed=s, method="camera_side", walk_filter=2,
                    labels=labels, **full).render_one(pattern) for s in (3, 4)]
    raw = [Renderer(scene, spp=256, seed=s, method="camera_side", **full).render_one(pattern)
           for s in (3, 4)]
    mask = labels >= 0
    diff = np.sqrt(np.mean(((per[0] + per[1]) / 2 - (one[0] + one[1]) / 2)[mask] ** 2))
    noise = np.sqrt((np.mean((per[0] - per[1])[mask] ** 2)
                     + np.mean((one[0] - one[1])[mask] ** 2)) / 4)
    assert diff <= 1.25 * noise, (diff, noise)
    assert (np.mean((per[0] - per[1])[mask] ** 2) < np.mean((raw[0] - raw[1])[mask] ** 2))
    with pytest.raises(ValueError, match="labels"):
        Renderer(scene, spp=4, seed=1, method="camera_side", walk_filter=2, **full)
    with pytest.raises(ValueError, match="walk_filter"):
        Renderer(scene, spp=4, seed=1, method="camera_side", walk_filter=2, labels=labels,
                 walk_rate=1, **full)
