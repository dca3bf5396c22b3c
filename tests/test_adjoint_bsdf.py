"""The light tracer on a normal-mapped surface against the closed form, with and without the
``adjoint`` wrapper (``simulator/rendering/adjoint_bsdf.py``).

The oracle: a plane with a uniform normal map tilting n_p by τ = 10° toward a directional
light of irradiance E = 1 (normal to the beam) at θ_l = 70°, a Lambertian BSDF of albedo
ρ = 0.5, seen from straight above. The normal-mapped BSDF's definition (radiance mode) gives
L = ρ/π · E · (ω_l·n_p) = ρ/π · cos 60° (0.0796); Mitsuba's own ``normalmap`` under
``ptracer`` gives ρ/π · E · cos θ_l · (ω_c·n_p)/(ω_c·n_g) = ρ/π · cos 70° · cos 10° (0.0536),
a third less (module docstring of ``adjoint_bsdf``).

Tolerance: 4 standard errors of the mean over the 64 pixels (every pixel has the same
expectation; SEM = pixel std / √64, each seed's own), measured ≈ 0.5 % at spp 16384.
"""
import math

import numpy as np
import pytest

from catadioptric.simulator.errors import InputError
from catadioptric.simulator.rendering.adjoint_bsdf import needs_adjoint, wrap
from catadioptric.simulator.runtime import mi

RHO, TILT, THETA = 0.5, math.radians(10.0), math.radians(70.0)
N_P = np.array([math.sin(TILT), 0.0, math.cos(TILT)])     # tilted toward the light (+x)
LIGHT = np.array([math.sin(THETA), 0.0, math.cos(THETA)])  # toward the light


def _bsdf(shadowing=False, flip=True):
    nm = np.tile((0.5 * (N_P + 1)).astype(np.float32), (4, 4, 1))
    return {"type": "normalmap", "use_shadowing_function": shadowing,
            "flip_invalid_normals": flip,
            "normalmap": {"type": "bitmap", "bitmap": mi.Bitmap(nm), "raw": True},
            "bsdf": {"type": "diffuse", "reflectance": RHO}}


def _render(integrator, bsdf, *, spp, seed=0):
    scene = mi.load_dict({
        "type": "scene", "integrator": {"type": integrator, "max_depth": 2},
        "sensor": {"type": "perspective", "fov": 1.0,
                   "to_world": mi.ScalarTransform4f().look_at(origin=[0, 0, 100],
                                                              target=[0, 0, 0], up=[0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": 8, "height": 8,
                            "pixel_format": "luminance", "rfilter": {"type": "box"}}},
        "plane": {"type": "rectangle", "to_world": mi.ScalarTransform4f().scale(2.0),
                  "bsdf": bsdf},
        "sun": {"type": "directional", "direction": list(-LIGHT), "irradiance": 1.0}})
    img = np.asarray(mi.render(scene, spp=spp, seed=seed), np.float64).ravel()
    return img.mean(), img.std(ddof=1) / math.sqrt(img.size)


def test_the_light_tracer_renders_the_normal_map_as_defined():
    """Wrapped, the light tracer gives the closed form within 4 SEM; Mitsuba's own
    ``normalmap`` gives its own (non-adjoint) closed form, 33 % below: the test tells them
    apart."""
    defined = RHO / math.pi * float(LIGHT @ N_P)
    unwrapped = RHO / math.pi * math.cos(THETA) * math.cos(TILT)
    mean, sem = _render("ptracer", wrap(_bsdf()), spp=16384)
    assert abs(mean - defined) <= 4 * sem, (mean, sem, defined)
    raw, sem_raw = _render("ptracer", mi.load_dict(_bsdf()), spp=16384)
    assert abs(raw - unwrapped) <= 4 * sem_raw, (raw, sem_raw, unwrapped)
    assert abs(raw - defined) > 20 * sem_raw


def test_with_the_shadow_terminator_the_light_tracer_agrees_with_the_path_tracer():
    """Mitsuba's default ``normalmap`` (``use_shadowing_function``, a factor on the BSDF's
    outgoing direction) has no closed form here: the light tracer, wrapped, against
    Mitsuba's ``path`` (an independent estimator of the same radiance), within 4 SE of the
    difference."""
    mean, sem = _render("ptracer", wrap(_bsdf(shadowing=True)), spp=16384, seed=1)
    ref, sem_ref = _render("path", mi.load_dict(_bsdf(shadowing=True)), spp=1024, seed=2)
    assert abs(mean - ref) <= 4 * math.hypot(sem, sem_ref), (mean, sem, ref, sem_ref)


def test_radiance_mode_is_the_nested_bsdf_bit_for_bit():
    """The camera side's renders do not change: ``path`` through the wrapper equals ``path``
    through the bare ``normalmap``, bit for bit."""
    a = _render("path", wrap(_bsdf(shadowing=True)), spp=16, seed=3)
    b = _render("path", mi.load_dict(_bsdf(shadowing=True)), spp=16, seed=3)
    assert a == b


def test_importance_mode_reflects_only():
    """A direction below the surface has no adjoint value, though the normal map's tilt puts
    it above the perturbed horizon, where the exchanged radiance evaluation alone (which
    checks only its own outgoing direction) is not 0 once the normal map does not flip
    invalid normals (``flip_invalid_normals = false``; Mitsuba's default flips them, and
    returns 0 there itself); above the surface the adjoint is the radiance value times
    |cos θ_o| / |cos θ_i|."""
    def value(bsdf, mode, wi, wo):
        return float(np.asarray(bsdf.eval(mi.BSDFContext(mode), _interaction(wi),
                                          mi.Vector3f(*map(float, wo)))).ravel()[0])

    wrapped, bare = wrap(_bsdf(flip=False)), mi.load_dict(_bsdf(flip=False))
    below = np.array([0.999, 0.0, -0.045])
    below /= np.linalg.norm(below)          # 2.6° below the surface, 7.4° above n_p's horizon
    assert below @ N_P > 0
    imp, rad = mi.TransportMode.Importance, mi.TransportMode.Radiance
    assert value(bare, rad, below, LIGHT) > 0          # the exchange alone would count it
    assert value(wrapped, imp, LIGHT, below) == 0.0
    up = (0.0, 0.0, 1.0)
    radiance = value(bare, rad, up, LIGHT)
    assert radiance == pytest.approx(RHO / math.pi * float(LIGHT @ N_P), rel=1e-4)
    assert value(wrapped, imp, LIGHT, up) == pytest.approx(radiance / math.cos(THETA), rel=1e-5)


def _quad(bsdf, vertex_tilt_deg):
    """A 6 mm square at z = 0 with texture coordinates and, tilted by ``vertex_tilt_deg``
    toward +y, vertex normals (a shading frame that is not the geometric one)."""
    t = math.radians(vertex_tilt_deg)
    props = mi.Properties()
    props["bsdf"] = bsdf
    m = mi.Mesh("quad", 4, 2, props=props, has_vertex_normals=True, has_vertex_texcoords=True)
    p = mi.traverse(m)
    p["vertex_positions"] = mi.Float([-3, -3, 0, 3, -3, 0, 3, 3, 0, -3, 3, 0])
    p["faces"] = mi.UInt32([0, 1, 2, 0, 2, 3])
    p["vertex_texcoords"] = mi.Float([0, 0, 1, 0, 1, 1, 0, 1])
    p["vertex_normals"] = mi.Float([0, math.sin(t), math.cos(t)] * 4)
    p.update()
    return m


def test_oblique_camera_and_vertex_normals_against_the_path_tracer():
    """Camera at 40° from the axis, light at 60° off the camera's plane, vertex normals tilted
    15° (ptracer's own Veach factor in play) under a 10° normal map: the wrapped light
    tracer equals ``path`` within 4 SE of the difference, Mitsuba's own ``normalmap`` does
    not (measured ≈ 30 % low, z ≈ −80)."""
    n_p = np.array([math.sin(TILT) * math.cos(0.7), math.sin(TILT) * math.sin(0.7),
                    math.cos(TILT)])
    nm = np.tile((0.5 * (n_p + 1)).astype(np.float32), (4, 4, 1))
    spec = {"type": "normalmap", "normalmap": {"type": "bitmap", "bitmap": mi.Bitmap(nm),
                                               "raw": True},
            "bsdf": {"type": "diffuse", "reflectance": RHO}}
    light = np.array([math.sin(math.radians(60)), 0.3, math.cos(math.radians(60))])
    light /= np.linalg.norm(light)
    c = math.radians(40)

    def render(integrator, bsdf, spp, seed):
        scene = mi.load_dict({
            "type": "scene", "integrator": {"type": integrator, "max_depth": 2},
            "sensor": {"type": "perspective", "fov": 2.0,
                       "to_world": mi.ScalarTransform4f().look_at(
                           origin=[0, -100 * math.sin(c), 100 * math.cos(c)],
                           target=[0, 0, 0], up=[1, 0, 0]),
                       "film": {"type": "hdrfilm", "width": 8, "height": 8,
                                "pixel_format": "luminance", "rfilter": {"type": "box"}}},
            "quad": _quad(bsdf, 15.0),
            "sun": {"type": "directional", "direction": list(-light), "irradiance": 1.0}})
        img = np.asarray(mi.render(scene, spp=spp, seed=seed), np.float64).ravel()
        return img.mean(), img.std(ddof=1) / math.sqrt(img.size)

    ref, se_ref = render("path", mi.load_dict(spec), 256, 1)
    got, se = render("ptracer", wrap(spec), 4096, 2)
    bare, se_bare = render("ptracer", mi.load_dict(spec), 4096, 3)
    assert abs(got - ref) <= 4 * math.hypot(se, se_ref), (got, se, ref, se_ref)
    assert abs(bare - ref) > 20 * math.hypot(se_bare, se_ref), (bare, ref)


def _interaction(wi):
    si = mi.SurfaceInteraction3f()
    si.uv = mi.Point2f(0.5, 0.5)
    si.sh_frame = mi.Frame3f(mi.Vector3f(0, 0, 1))
    si.n = mi.Normal3f(0, 0, 1)
    si.wi = mi.Vector3f(*map(float, wi))
    return si


def test_sampled_weights_average_to_the_adjoints_integral():
    """The light tracer's sampled bounces: the mean importance-mode sample weight over 2²⁰
    samples equals ∫ f*(ω_i → ω_o) dω_o, a quadrature of the wrapper's importance-mode
    ``eval`` on a 512 × 2048 grid of the hemisphere, within 4 SE (the weights' own
    scatter), for a rough conductor under a 10° normal map that does not flip invalid
    normals (with the flip, the sampler misses a sliver: module docstring). The nested
    weights (what Mitsuba's ``normalmap`` samples) average about half: the test tells
    them apart."""
    spec = {**_bsdf(flip=False), "bsdf": {"type": "roughconductor", "material": "Au",
                                         "alpha": 0.3}}
    wrapped, bare = wrap(spec), mi.load_dict(spec)
    imp = mi.BSDFContext(mi.TransportMode.Importance)
    n = 1 << 20
    rng = np.random.default_rng(5)
    u1 = mi.Float(rng.random(n, dtype=np.float32))
    u2 = mi.Point2f(rng.random(n, dtype=np.float32), rng.random(n, dtype=np.float32))
    si = _interaction(LIGHT)
    weights = {}
    for name, bsdf in (("wrapped", wrapped), ("bare", bare)):
        _, w = bsdf.sample(imp, si, u1, u2)
        weights[name] = np.asarray(w, np.float64).ravel()
    nt, nph = 512, 2048
    t = (np.arange(nt) + 0.5) / nt * (math.pi / 2)
    ph = (np.arange(nph) + 0.5) / nph * 2 * math.pi
    T, P = np.meshgrid(t, ph, indexing="ij")
    d = np.stack([np.sin(T) * np.cos(P), np.sin(T) * np.sin(P), np.cos(T)], -1).reshape(-1, 3)
    f = np.asarray(wrapped.eval(imp, si, mi.Vector3f(*d.T.astype(np.float32))),
                   np.float64).ravel()
    integral = float(np.sum(f * np.sin(T).ravel()) * (math.pi / 2 / nt) * (2 * math.pi / nph))
    w = weights["wrapped"]
    sem = w.std(ddof=1) / math.sqrt(n)
    assert abs(w.mean() - integral) <= 4 * sem + 1e-3 * integral, (w.mean(), sem, integral)
    assert abs(weights["bare"].mean() - integral) > 0.1 * integral


def test_a_delta_lobe_keeps_its_weight_with_the_shading_factor():
    """A smooth conductor under a 10° normal map, light at 70°: the sampled mirror direction
    about n_p carries the conductor's Fresnel reflectance at the perturbed incidence angle
    (Mitsuba's bare ``conductor`` sampled at that angle, the oracle) times
    |cos θ_o| / |cos θ_i| in the shading frame (the adjoint, module docstring), not 0."""
    spec = {**_bsdf(), "bsdf": {"type": "conductor", "material": "Au"}}
    imp = mi.BSDFContext(mi.TransportMode.Importance)
    bs, w = wrap(spec).sample(imp, _interaction(LIGHT), mi.Float(0.5), mi.Point2f(0.5, 0.5))
    wo = np.array([bs.wo.x[0], bs.wo.y[0], bs.wo.z[0]])
    np.testing.assert_allclose(wo, 2 * (LIGHT @ N_P) * N_P - LIGHT, atol=1e-5)
    theta_p = math.acos(float(LIGHT @ N_P))
    _, fresnel = mi.load_dict({"type": "conductor", "material": "Au"}).sample(
        imp, _interaction([math.sin(theta_p), 0, math.cos(theta_p)]), mi.Float(0.5),
        mi.Point2f(0.5, 0.5))
    expected = float(np.asarray(fresnel).ravel()[0]) * abs(wo[2]) / abs(LIGHT[2])
    assert float(np.asarray(w).ravel()[0]) == pytest.approx(expected, rel=1e-5)


def test_wrap_only_where_a_normal_or_bump_map_is():
    assert needs_adjoint(_bsdf())
    assert needs_adjoint({"type": "blendbsdf", "bsdf_0": _bsdf(), "bsdf_1": {"type": "diffuse"}})
    assert not needs_adjoint({"type": "roughconductor", "material": "Au"})
    assert "Adjoint" in str(wrap(_bsdf()))
    assert "Adjoint" not in str(wrap({"type": "diffuse"}))
    # a transmitting normal-mapped BSDF is left as Mitsuba loads it; the plugin refuses it
    glass = {**_bsdf(), "bsdf": {"type": "dielectric"}}
    assert "Adjoint" not in str(wrap(glass))
    with pytest.raises((InputError, RuntimeError), match="transmits"):  # Mitsuba re-raises
        mi.load_dict({"type": "adjoint", "bsdf": mi.load_dict(glass)})
