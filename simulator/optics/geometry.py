"""Device geometry and the parabolic projection Φ (paper eqs. 3–5, 7).

Coordinates: origin at the mirror focus F, +z along the optical axis toward the camera.
The mirror is ``z = f − r²/(4f)`` (eq. 3). A direction
ω = (θ, φ) is where light arrives at F *from*; θ is measured from +z, φ from +x toward +y.
World direction of ω: ``(sin θ cos φ, sin θ sin φ, cos θ)``.

All lengths in [mm], angles in [rad] unless a name ends in ``_deg``.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..errors import InputError


@dataclasses.dataclass(frozen=True)
class DeviceGeometry:
    """Parameters of the catadioptric device (frozen, validated).

    Parameters
    ----------
    focal_length_mm:
        Focal length f of the paraboloid mirror [mm] (eq. 3). The hemisphere Ω⁺ of the paper
        has radius 2f.
    hole_radius_mm:
        Radius r_h of the centre hole through which the camera looks [mm]. It fixes
        θ_min = 2·atan(r_h / 2f): directions closer to the axis cannot be lit.
    rim_radius_mm:
        Outer radius of the mirror [mm]; ``2f`` reaches θ = 90° (the horizon), a larger rim
        reaches below it. ``None`` means ``2f``.

    The defaults (f = 50 mm, r_h = 13 mm → θ_min ≈ 14.8°) follow the prototype of issue 3:
    a 20 mm object fits well inside the focal region and the 26 mm hole leaves the camera a
    clear view of it.
    """

    focal_length_mm: float = 50.0
    hole_radius_mm: float = 13.0
    rim_radius_mm: float | None = None
    true_focal_length_mm: float | None = None

    def __post_init__(self) -> None:
        f = self.focal_length_mm
        if not (isinstance(f, (int, float)) and math.isfinite(f) and f > 0):
            raise InputError(f"focal_length_mm must be a positive number [mm], got {f!r}")
        rim = 2.0 * f if self.rim_radius_mm is None else self.rim_radius_mm
        if not (isinstance(rim, (int, float)) and math.isfinite(rim) and rim > 0):
            raise InputError(f"rim_radius_mm must be a positive number [mm], got {rim!r}")
        object.__setattr__(self, "rim_radius_mm", float(rim))
        h = self.hole_radius_mm
        if not (isinstance(h, (int, float)) and math.isfinite(h) and 0 <= h < rim):
            raise InputError(
                f"hole_radius_mm must be in [0, rim_radius_mm = {rim:g}) [mm], got {h!r}")
        t = self.true_focal_length_mm
        if t is not None and not (isinstance(t, (int, float)) and math.isfinite(t)
                                  and 0.5 * f <= t <= 2.0 * f):
            raise InputError(f"true_focal_length_mm must be within [f/2, 2f] = [{0.5 * f:g}, "
                             f"{2 * f:g}] [mm], got {t!r}")

    def built(self) -> "DeviceGeometry":
        """The mirror as built: this geometry with f = ``true_focal_length_mm`` (the same
        hole and rim radii [mm]); itself where no true focal length is given."""
        if self.true_focal_length_mm is None:
            return self
        return DeviceGeometry(focal_length_mm=float(self.true_focal_length_mm),
                              hole_radius_mm=self.hole_radius_mm,
                              rim_radius_mm=self.rim_radius_mm)

    # -- derived angles ------------------------------------------------------------------
    @property
    def theta_min(self) -> float:
        """Smallest polar angle that can be lit, 2·atan(r_h / 2f) [rad]."""
        return float(phi_inverse_rho(self.hole_radius_mm, self.focal_length_mm))

    @property
    def theta_max(self) -> float:
        """Largest polar angle reached by the rim, 2·atan(r_rim / 2f) [rad] (π/2 at r = 2f)."""
        return float(phi_inverse_rho(self.rim_radius_mm, self.focal_length_mm))

    @property
    def theta_min_deg(self) -> float:
        return math.degrees(self.theta_min)

    @property
    def theta_max_deg(self) -> float:
        return math.degrees(self.theta_max)

    # -- projection ---------------------------------------------------------------------
    def phi(self, theta, phi):
        """Φ: (θ, φ) ↦ (ρ, φ) = (2f·tan(θ/2), φ) (eq. 5). ρ in [mm]."""
        return phi_rho(theta, self.focal_length_mm), np.asarray(phi, dtype=float)

    def phi_inverse(self, rho, varphi):
        """Φ⁻¹: (ρ, φ) ↦ (2·atan(ρ / 2f), φ) [rad]."""
        return phi_inverse_rho(rho, self.focal_length_mm), np.asarray(varphi, dtype=float)

    def mirror_z(self, r):
        """Mirror height z = f − r²/(4f) at radius r (eq. 3) [mm]."""
        r = np.asarray(r, dtype=float)
        f = self.focal_length_mm
        return f - r * r / (4.0 * f)

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        if d["true_focal_length_mm"] is None:
            del d["true_focal_length_mm"]
        d.update(theta_min_deg=self.theta_min_deg, theta_max_deg=self.theta_max_deg)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "DeviceGeometry":
        names = {f.name for f in dataclasses.fields(cls)}
        derived = {"theta_min_deg", "theta_max_deg"}
        unknown = set(d) - names - derived
        if unknown:
            raise InputError(f"unknown device parameter(s): {sorted(unknown)}; "
                             f"expected {sorted(names)}")
        return cls(**{k: v for k, v in d.items() if k in names})


def phi_rho(theta, focal_length_mm: float):
    """Radial part of Φ: ρ = 2f·tan(θ/2) [mm] for θ in [rad] (eq. 5)."""
    return 2.0 * focal_length_mm * np.tan(0.5 * np.asarray(theta, dtype=float))


def phi_inverse_rho(rho, focal_length_mm: float):
    """Radial part of Φ⁻¹: θ = 2·atan(ρ / 2f) [rad] for ρ in [mm]."""
    return 2.0 * np.arctan(np.asarray(rho, dtype=float) / (2.0 * focal_length_mm))


def projection_jacobian(theta, focal_length_mm: float):
    """Area/solid-angle Jacobian of Φ: dA/dω = f² / cos⁴(θ/2) [mm²/sr].

    dA is the area in the projector (lens) plane, dω the solid angle at F. From
    ρ = 2f·tan(θ/2): dA = ρ dρ dφ = 2f² tan(θ/2)/cos²(θ/2) dθ dφ and dω = sin θ dθ dφ.
    Power maps with it; radiance does not.
    """
    c = np.cos(0.5 * np.asarray(theta, dtype=float))
    return focal_length_mm ** 2 / c ** 4


def stereographic_rho(theta, radius_mm: float):
    """Stereographic projection from the south pole of a sphere of radius R onto z = 0:
    ρ = R·sin θ / (1 + cos θ) [mm]. With R = 2f it equals Φ (Geyer & Daniilidis)."""
    theta = np.asarray(theta, dtype=float)
    return radius_mm * np.sin(theta) / (1.0 + np.cos(theta))


def direction(theta, phi):
    """Unit vector(s) (sin θ cos φ, sin θ sin φ, cos θ), shape (..., 3)."""
    theta = np.asarray(theta, dtype=float)
    phi = np.asarray(phi, dtype=float)
    st = np.sin(theta)
    return np.stack([st * np.cos(phi), st * np.sin(phi), np.cos(theta)], axis=-1)


def central_angle(theta1, phi1, theta2, phi2):
    """Central-angle distance d_A between two directions [rad] (eq. 7).

    Evaluated as ``atan2(|u×v|, u·v)``, which equals eq. 7's
    ``arccos(sin θ₁ sin θ₂ cos(φ₁−φ₂) + cos θ₁ cos θ₂)`` but stays accurate for small angles.
    Broadcasts over its arguments.
    """
    u = direction(theta1, phi1)
    v = direction(theta2, phi2)
    u, v = np.broadcast_arrays(u, v)
    cross = np.linalg.norm(np.cross(u, v), axis=-1)
    dot = np.sum(u * v, axis=-1)
    return np.arctan2(cross, dot)


#: Unit roundoff of IEEE float32, 2⁻²⁴ (half an ulp of 1): the relative resolution of
#: every direction component that comes back from Mitsuba's single-precision variants.
FLOAT32_EPS = 2.0 ** -24


def angle_between(u, v):
    """Angle between the vectors ``u`` and ``v`` (shape (..., 3)) [rad], in float64.

    Evaluated as ``atan2(|u×v|, u·v)``: well conditioned at every angle, and independent of
    the vectors' lengths. ``arccos(u·v)`` is not: near 0 an error δ in the cosine becomes
    √(2δ) in the angle, so a float32 unit vector whose length is off by 2 ulps (what a
    single-precision ``normalize`` gives) reads as 0.028° away from itself."""
    u = np.asarray(u, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    u, v = np.broadcast_arrays(u, v)
    return np.arctan2(np.linalg.norm(np.cross(u, v), axis=-1), np.sum(u * v, axis=-1))


def angle_to_axis(d):
    """Angle of the direction(s) ``d`` (shape (..., 3)) to +z [rad], float64:
    ``atan2(√(d_x² + d_y²), d_z)`` — the transverse over the axial component, so it
    resolves angles far below float32's √(2·2⁻²⁴) ≈ 0.028° limit of ``arccos(d_z)``."""
    d = np.asarray(d, dtype=np.float64)
    return np.arctan2(np.hypot(d[..., 0], d[..., 1]), d[..., 2])


def cap_disk(theta_c: float, phi_c: float, delta: float, focal_length_mm: float) -> tuple:
    """The image under Φ of the cap of angular diameter δ centred at (θ_c, φ_c) [rad]: a disk
    in the projector plane (Φ is a stereographic projection, which maps circles to circles),
    as (centre x, centre y, radius) [mm]. Its radial extent is ρ(θ_c ± δ/2), signed, so that
    a cap over the axis is a disk around it too."""
    a = 0.5 * delta
    rho1 = 2 * focal_length_mm * math.tan((theta_c - a) / 2)
    rho2 = 2 * focal_length_mm * math.tan(min(theta_c + a, math.pi - 1e-6) / 2)
    rc = 0.5 * (rho1 + rho2)
    return rc * math.cos(phi_c), rc * math.sin(phi_c), 0.5 * (rho2 - rho1)


def cap_solid_angle(delta):
    """Solid angle of a spherical cap of angular diameter δ [rad]: 2π(1 − cos(δ/2)) [sr]."""
    return 2.0 * np.pi * (1.0 - np.cos(0.5 * np.asarray(delta, dtype=float)))


def cap_cosine_integral(theta_c, delta):
    """∫_cap cos θ dω [sr] for a cap of angular diameter δ centred at polar angle θ_c.

    Closed form π·sin²(δ/2)·cos θ_c, valid while the cap lies wholly above the horizon
    (θ_c + δ/2 ≤ π/2). This is the irradiance [W/m²] from unit radiance in the cap.
    """
    theta_c = np.asarray(theta_c, dtype=float)
    a = 0.5 * np.asarray(delta, dtype=float)
    if np.any(theta_c + a > np.pi / 2 + 1e-12):
        raise InputError("cap_cosine_integral: the cap crosses the horizon")
    return np.pi * np.sin(a) ** 2 * np.cos(theta_c)
