import math

import numpy as np
import pytest

from catadioptric.simulator.optics.geometry import (
    DeviceGeometry,
    angle_between,
    angle_to_axis,
    cap_cosine_integral,
    cap_disk,
    cap_solid_angle,
    central_angle,
    direction,
    phi_inverse_rho,
    phi_rho,
    projection_jacobian,
    stereographic_rho,
)

RNG = np.random.default_rng(12345)


@pytest.mark.parametrize("f", [10.0, 50.0, 137.5])
def test_phi_round_trip(f):
    g = DeviceGeometry(focal_length_mm=f, hole_radius_mm=0.1 * f)
    theta = RNG.uniform(0, math.pi / 2, 1000)
    phi = RNG.uniform(0, 2 * math.pi, 1000)
    rho, varphi = g.phi(theta, phi)
    t2, p2 = g.phi_inverse(rho, varphi)
    np.testing.assert_allclose(t2, theta, atol=1e-12)
    np.testing.assert_allclose(p2, phi, atol=0)
    rho_r = RNG.uniform(0, 2 * f, 1000)
    np.testing.assert_allclose(phi_rho(phi_inverse_rho(rho_r, f), f), rho_r, rtol=1e-12, atol=1e-12)


def test_phi_matches_eq4_and_stereographic():
    f = 50.0
    theta = np.linspace(1e-3, math.pi / 2, 500)
    rho = phi_rho(theta, f)
    # eq. 4: tan θ = ρ / (f − ρ²/4f)
    np.testing.assert_allclose(np.arctan2(rho, f - rho ** 2 / (4 * f)), theta, atol=1e-12)
    # stereographic projection from the south pole of the sphere of radius 2f
    np.testing.assert_allclose(stereographic_rho(theta, 2 * f), rho, rtol=1e-12)
    assert phi_rho(math.pi / 2, f) == pytest.approx(2 * f)  # the rim at r = 2f is θ = 90°


def test_reflection_through_focus():
    """An axial ray at radius ρ reflects off the paraboloid (eq. 3) into the direction Φ⁻¹(ρ)."""
    g = DeviceGeometry()
    f = g.focal_length_mm
    rho = np.linspace(1, 2 * f, 50)
    z = g.mirror_z(rho)
    n = np.stack([rho / (2 * f), np.zeros_like(rho), np.ones_like(rho)], -1)  # ∇(z + r²/4f)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    d = np.array([0.0, 0.0, 1.0])  # travelling toward +z (from the lens, below the mirror)
    r = d - 2 * (n @ d)[:, None] * n
    to_focus = -np.stack([rho, np.zeros_like(rho), z], -1)
    to_focus /= np.linalg.norm(to_focus, axis=-1, keepdims=True)
    np.testing.assert_allclose(r, to_focus, atol=1e-12)
    theta, _ = g.phi_inverse(rho, 0.0)  # light arrives at F from the mirror point R
    np.testing.assert_allclose(np.arccos(-to_focus[:, 2]), theta, atol=1e-9)


def test_jacobian_against_finite_differences():
    f = 50.0
    theta = np.linspace(0.1, 1.5, 30)
    h = 1e-6
    # dA/dω = ρ dρ / (sin θ dθ)
    rho = phi_rho(theta, f)
    drho = (phi_rho(theta + h, f) - phi_rho(theta - h, f)) / (2 * h)
    np.testing.assert_allclose(rho * drho / np.sin(theta), projection_jacobian(theta, f), rtol=1e-7)


def test_theta_min_from_hole():
    g = DeviceGeometry(focal_length_mm=50, hole_radius_mm=13)
    assert g.theta_min == pytest.approx(2 * math.atan(13 / 100))
    assert g.theta_max_deg == pytest.approx(90.0)
    assert DeviceGeometry.from_dict(g.to_dict()) == g


def test_central_angle_eq7():
    t1, p1, t2, p2 = (RNG.uniform(0, math.pi / 2, 200), RNG.uniform(0, 2 * math.pi, 200),
                      RNG.uniform(0, math.pi / 2, 200), RNG.uniform(0, 2 * math.pi, 200))
    eq7 = np.arccos(np.clip(np.sin(t1) * np.sin(t2) * np.cos(p1 - p2) + np.cos(t1) * np.cos(t2), -1, 1))
    np.testing.assert_allclose(central_angle(t1, p1, t2, p2), eq7, atol=1e-7)
    assert central_angle(0.3, 0.2, 0.3, 0.2) == pytest.approx(0.0, abs=1e-15)


def test_cap_closed_forms_against_quadrature():
    delta, tc = math.radians(15), math.radians(40)
    n = 2000
    t = (np.arange(n) + 0.5) / n * math.pi / 2
    p = (np.arange(2 * n) + 0.5) / (2 * n) * 2 * math.pi
    T, P = np.meshgrid(t, p, indexing="ij")
    inside = central_angle(T, P, tc, 0.0) <= delta / 2
    dom = np.sin(T) * (math.pi / 2 / n) * (math.pi / n)
    assert (inside * dom).sum() == pytest.approx(cap_solid_angle(delta), rel=2e-3)
    assert (inside * np.cos(T) * dom).sum() == pytest.approx(cap_cosine_integral(tc, delta), rel=2e-3)


@pytest.mark.parametrize("kw, word", [
    (dict(focal_length_mm=-1), "focal_length_mm"),
    (dict(focal_length_mm=float("nan")), "focal_length_mm"),
    (dict(hole_radius_mm=200), "hole_radius_mm"),
    (dict(rim_radius_mm=0), "rim_radius_mm"),
])
def test_bad_geometry_names_parameter(kw, word):
    with pytest.raises(ValueError, match=word):
        DeviceGeometry(**kw)


def test_unknown_parameter_named():
    with pytest.raises(ValueError, match="focal_lenght"):
        DeviceGeometry.from_dict({"focal_lenght": 3})


def test_direction_unit():
    d = direction(RNG.uniform(0, 3, 10), RNG.uniform(0, 6, 10))
    np.testing.assert_allclose(np.linalg.norm(d, axis=-1), 1.0)


def test_small_angles_are_resolved_below_float32_arccos():
    """Oracle: a direction rotated by a known tiny angle (closed form), and a float32 unit
    vector whose length is off by 2 ulps — what a single-precision normalize gives, and what
    made arccos(d_z) read 0.028° on an AVX2 CPU (√(2·2·2⁻²⁴) rad)."""
    for a in (1e-9, 1e-6, 1e-3, 0.5, 3.0):
        u = np.array([0.0, 0.0, 1.0])
        v = np.array([math.sin(a), 0.0, math.cos(a)])
        assert angle_between(u, v) == pytest.approx(a, rel=1e-9)
        assert angle_to_axis(v) == pytest.approx(a, rel=1e-9)
    short = np.array([0.0, 0.0, 1.0 - 2 * 2.0 ** -24], np.float32)
    assert angle_to_axis(short) == 0.0
    assert angle_between(short, np.array([0, 0, 1], np.float32)) == 0.0
    assert math.degrees(np.arccos(short[2])) > 0.02  # the ill-conditioned form
    tilted = np.array([3e-7, 0.0, 1.0 - 2 * 2.0 ** -24], np.float32)  # 3e-7 rad off axis
    assert angle_to_axis(tilted) == pytest.approx(3e-7, rel=1e-6)



@pytest.mark.parametrize("theta_deg, phi_deg", [(0.0, 0.0), (5.0, 30.0), (40.0, 200.0),
                                                (82.0, 300.0)])
def test_cap_disk_is_the_image_of_the_cap(theta_deg, phi_deg):
    """Oracle: points on the cap's boundary circle (angular distance δ/2 from its centre,
    built by rotating about the centre direction), mapped by Φ one by one, lie on the disk's
    circle; the centre direction maps inside it."""
    f, delta = 50.0, math.radians(15.0)
    tc, pc = math.radians(theta_deg), math.radians(phi_deg)
    cx, cy, rad = cap_disk(tc, pc, delta, f)
    c = direction(tc, pc)
    e1 = np.cross(c, [0.0, 1.0, 0.0] if abs(c[1]) < 0.9 else [1.0, 0.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(c, e1)
    s = np.linspace(0, 2 * np.pi, 64, endpoint=False)[:, None]
    d = math.cos(delta / 2) * c + math.sin(delta / 2) * (np.cos(s) * e1 + np.sin(s) * e2)
    th = np.arctan2(np.hypot(d[:, 0], d[:, 1]), d[:, 2])
    ph = np.arctan2(d[:, 1], d[:, 0])
    rho = phi_rho(th, f)
    px, py = rho * np.cos(ph), rho * np.sin(ph)
    np.testing.assert_allclose(np.hypot(px - cx, py - cy), rad, rtol=1e-9)
    rho_c = phi_rho(tc, f)
    assert math.hypot(rho_c * math.cos(pc) - cx, rho_c * math.sin(pc) - cy) < rad
