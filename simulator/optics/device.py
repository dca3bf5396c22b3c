"""The device's optics: the paraboloid mirror (eq. 3), its roughness, the lens and projector.

:class:`DeviceOptics` holds what the parabolic projection (``DeviceGeometry``) does not: the
Fresnel lens (focal length, plane, radius, ideal or faceted), the mirror's GGX roughness and
metal, the projector's resolution (its field of view follows from the lens), and the camera
distance. :func:`mirror_transfer` is the device's radiometric transfer at F, derived from the
mirror BSDF itself (``catadioptric.simulator.optics.calibration`` turns it into a calibration).

The mirror ``z = f − r²/(4f)`` for r in [r_hole, r_rim] is tessellated on rings × segments
with *analytic* vertex normals ``n ∝ −(x/2f, y/2f, 1)`` (pointing toward F, the reflecting
side), so Mitsuba interpolates the true normal field across each flat triangle. Lengths in
[mm].
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from .. import checks as ck
from ..checks import check_fields
from ..errors import InputError
from .geometry import DeviceGeometry, angle_between, direction

LENS_KINDS = ("ideal", "faceted")


#: Type and range of every optics parameter (lengths [mm]).
OPTICS_CHECKS = {
    "lens_focal_length_mm": ck.num(0, 1e4, open_lo=True), "lens_z_mm": ck.num(-1e4, 0),
    "lens_radius_mm": ck.num(0, 1e4, open_lo=True), "lens": ck.one_of(*LENS_KINDS),
    "lens_pitch_mm": ck.num(0, 50, open_lo=True), "mirror_alpha": ck.num(0.001, 1.0),
    "mirror_bounces": ck.int_in(1, 16), "mirror_material": ck.one_of(*ck.MITSUBA_CONDUCTORS),
    "mirror_rings": ck.int_in(2, 4096), "mirror_segments": ck.int_in(8, 8192),
    "projector_resolution": ck.int_in(2, 8192),
    "camera_distance_mm": ck.num(0, 1e5, open_lo=True),
    "true_mirror_alpha": ck.num(0.001, 1.0, optional=True),
}


@dataclasses.dataclass(frozen=True)
class DeviceOptics:
    """Optics of the device rung beyond the projection Φ (frozen, validated).

    Parameters
    ----------
    lens_focal_length_mm:
        Focal length f_L of the Fresnel lens [mm]; the projector's centre of projection sits
        at its focal point, so a projector pixel at normalised image coordinate (u, v) leaves
        the lens as an axial ray at (x, y) = f_L·(u, v). The projector's field of view covers
        the rim: fov = 2·atan(r_rim / f_L) (36.9° for 100 mm / 300 mm, a throw ratio of 1.5,
        typical of LCD projectors; a longer f_L bends rays less in the Fresnel lens).
    lens_z_mm:
        Plane of the lens [mm], below the mirror rim (z = 0) and the object.
    lens_radius_mm:
        Clear radius of the lens [mm]; must cover the rim radius.
    lens:
        ``"ideal"`` (thin lens, :mod:`catadioptric.simulator.optics.lens`) or ``"faceted"`` (PMMA Fresnel mesh,
        :mod:`catadioptric.simulator.optics.fresnel_lens`).
    lens_pitch_mm:
        Groove pitch of the faceted lens [mm].
    mirror_alpha:
        GGX roughness α of the mirror (the paper's wax coating), [dimensionless]. It spreads
        the focus over the object, and it scatters light from one mirror point onto others:
        the concave mirror then lights the object a second time from other directions
        (crosstalk that no per-direction calibration removes). Default 0.2, from the charts of
        ``catadioptric validate-geometry``: the largest α whose crosstalk keeps every
        calibrated basis direction within 5 % of the distant rung (outer ring at F: +2.7 % at
        α = 0.2, +11.6 % at 0.3, +29.8 % at 0.45); the field then falls to 0.78 of its centre
        value at 10 mm (within 5 % up to r ≈ 5 mm; 0.90 at α = 0.3, 0.97 at 0.45), and 5.9 %
        of the projector's power reaches the 20 mm object (1.3 % at 0.45).
    mirror_bounces:
        Scattering events on the way from the beam to the object point the camera sees:
        1 = beam → mirror → object, the single-scatter transport that the calibration
        corrects; the default 3 adds two more anywhere (mirror → mirror, object → mirror →
        object). The light tracer (ptracer depth) and the camera-side renderers
        (:mod:`catadioptric.simulator.rendering.integrators.device_field`) follow the same number. Each further event adds
        less: at α = 0.45 the second adds 5.6 % under the uniform pattern, the third
        0.7 %; at α = 0.2 all extra light at F is 0.04–0.35 % on the inner rings and 2.7 %
        on the outer one.
    mirror_material:
        Conductor of the mirror (Mitsuba's named IOR data), ``"Al"``.
    mirror_rings, mirror_segments:
        Tessellation of the mirror (Φ error 0.0015° at 160 × 256).
    projector_resolution:
        Projector image [px], square, covering [−r_rim, r_rim]² in the lens plane.
    true_mirror_alpha:
        The mirror's roughness *as built*, where it is not ``mirror_alpha``: the mirror
        scatters with it, while the calibration c(θ) of the projector images stays that of
        ``mirror_alpha`` (as a device whose software assumes it computes them).
        ``catadioptric calibrate`` fits it from captures. ``None``: as ``mirror_alpha``.
    camera_distance_mm:
        Camera (pinhole, looking down −z through the hole) height above F [mm]; far enough
        that its view angles over the field stay within ±0.5° of the axis (the distant rung's
        camera is orthographic).
    """

    lens_focal_length_mm: float = 300.0
    lens_z_mm: float = -20.0
    lens_radius_mm: float = 105.0
    lens: str = "ideal"
    lens_pitch_mm: float = 0.5
    mirror_alpha: float = 0.2
    mirror_bounces: int = 3
    mirror_material: str = "Al"
    mirror_rings: int = 160
    mirror_segments: int = 256
    projector_resolution: int = 512
    camera_distance_mm: float = 1000.0
    true_mirror_alpha: float | None = None

    def __post_init__(self):
        check_fields(dataclasses.asdict(self), OPTICS_CHECKS, "")
        if not self.lens_z_mm < 0:
            raise InputError(f"lens_z_mm must be below the rim plane z = 0 [mm], "
                             f"got {self.lens_z_mm!r}")

    def check(self, geometry: DeviceGeometry) -> None:
        """Raise ``ValueError`` where these optics do not fit ``geometry``."""
        if self.lens_radius_mm < geometry.rim_radius_mm:
            raise InputError(f"lens_radius_mm = {self.lens_radius_mm:g} does not cover the "
                             f"mirror rim ({geometry.rim_radius_mm:g} mm)")

    def projector_fov_deg(self, geometry: DeviceGeometry) -> float:
        """Horizontal field of view of the projector [deg]: its image spans ±r_rim."""
        return math.degrees(2 * math.atan(geometry.rim_radius_mm / self.lens_focal_length_mm))

    def projector_z_mm(self) -> float:
        """Height of the projector's centre of projection (the lens's focal point) [mm]."""
        return self.lens_z_mm - self.lens_focal_length_mm

    def mirror_bsdf(self, *, built: bool = False) -> dict:
        """The mirror as a GGX rough conductor (the paper's wax-coated paraboloid): of
        ``mirror_alpha`` (what the calibration assumes), or ``built``: of
        ``true_mirror_alpha`` where given (what the light meets)."""
        a = self.true_mirror_alpha if built and self.true_mirror_alpha is not None \
            else self.mirror_alpha
        return {"type": "roughconductor", "material": self.mirror_material,
                "distribution": "ggx", "alpha": float(a)}

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        if d["true_mirror_alpha"] is None:
            del d["true_mirror_alpha"]
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "DeviceOptics":
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(d) - names
        if unknown:
            raise InputError(f"unknown device optics keys: {sorted(unknown)}")
        return cls(**d)


def paraboloid_mesh(geometry: DeviceGeometry, *, rings: int = 160, segments: int = 256):
    """Trimesh of the mirror between hole and rim, with analytic vertex normals."""
    if not (isinstance(rings, int) and rings >= 2 and isinstance(segments, int) and segments >= 8):
        raise InputError("rings must be an integer >= 2 and segments an integer >= 8")
    f = geometry.focal_length_mm
    # rings equally spaced in θ (through Φ), denser in r toward the rim where dr/dθ grows
    t = np.linspace(geometry.theta_min, geometry.theta_max, rings)
    r = 2 * f * np.tan(t / 2)
    p = np.arange(segments) * 2 * math.pi / segments
    R, P = np.meshgrid(r, p, indexing="ij")
    x, y = R * np.cos(P), R * np.sin(P)
    z = geometry.mirror_z(R)
    verts = np.stack([x, y, z], -1).reshape(-1, 3)
    n = -np.stack([x / (2 * f), y / (2 * f), np.ones_like(x)], -1).reshape(-1, 3)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    i, j = np.meshgrid(np.arange(rings - 1), np.arange(segments), indexing="ij")
    a = i * segments + j
    b = i * segments + (j + 1) % segments
    c, d = a + segments, b + segments
    # two triangles per quad, quad by quad; winding: geometric normal toward F too
    faces = np.stack([np.stack([a, b, c], -1), np.stack([b, d, c], -1)], -2).reshape(-1, 3)
    import trimesh  # imported here: loading a scene file must not wait for it
    mesh = trimesh.Trimesh(verts, faces, vertex_normals=n, process=False)
    return mesh


def mirror_shape(geometry: DeviceGeometry, *, rings: int = 160, segments: int = 256,
                 bsdf: dict | None = None):
    """The mirror as a Mitsuba mesh (``mi.Mesh``) with its analytic vertex normals."""
    from ..runtime import mi
    mesh = paraboloid_mesh(geometry, rings=rings, segments=segments)
    v = np.asarray(mesh.vertices, np.float32)
    fcs = np.asarray(mesh.faces, np.uint32)
    props = mi.Properties()
    props["bsdf"] = mi.load_dict(bsdf or {"type": "conductor", "material": "Al"})
    m = mi.Mesh("mirror", v.shape[0], fcs.shape[0], props=props, has_vertex_normals=True)
    params = mi.traverse(m)
    params["vertex_positions"] = mi.Float(v.ravel())
    params["faces"] = mi.UInt32(fcs.ravel())
    params["vertex_normals"] = mi.Float(np.asarray(mesh.vertex_normals, np.float32).ravel())
    params.update()
    return m


def trace_phi(geometry: DeviceGeometry, *, n_rays: int = 20000, theta_max_deg: float = 89.0,
              rings: int = 160, segments: int = 256, seed: int = 0) -> dict:
    """Trace axial rays from projector-plane points through the Mitsuba mirror mesh.

    For each ray at (ρ, φ) (ρ from Φ(θ) with θ uniform in [θ_min, theta_max]) the reflection
    about Mitsuba's shading normal gives the direction in which the light arrives at F; it is
    compared with Φ⁻¹(ρ, φ) = (2·atan(ρ/2f), φ) (eq. 5). Also returns how far the reflected
    rays pass from F [mm]. Returns arrays ``theta`` [rad], ``error_deg``, ``miss_mm``.
    """
    from ..runtime import mi
    rng = np.random.default_rng(seed)
    th = rng.uniform(geometry.theta_min + 1e-6, math.radians(theta_max_deg), n_rays)
    ph = rng.uniform(0, 2 * math.pi, n_rays)
    rho, _ = geometry.phi(th, ph)
    scene = mi.load_dict({"type": "scene",
                          "mirror": mirror_shape(geometry, rings=rings, segments=segments)})
    o = np.stack([rho * np.cos(ph), rho * np.sin(ph), np.full(n_rays, -50.0)], 0)
    ray = mi.Ray3f(mi.Point3f(o.astype(np.float32)), mi.Vector3f(0.0, 0.0, 1.0))
    si = scene.ray_intersect(ray)
    hit = np.array(si.is_valid())
    nrm = np.array(si.sh_frame.n).T.astype(np.float64)
    p = np.array(si.p).T.astype(np.float64)
    d = np.array([0.0, 0.0, 1.0])
    refl = d - 2 * (nrm @ d)[:, None] * nrm
    refl /= np.linalg.norm(refl, axis=1, keepdims=True)
    arrive = -refl  # light arrives at F from this direction
    expect = direction(th, ph)
    err = np.degrees(angle_between(arrive, expect))
    # distance of the reflected line from F (origin)
    miss = np.linalg.norm(np.cross(p, refl), axis=1)
    return {"theta": th[hit], "error_deg": err[hit], "miss_mm": miss[hit],
            "hit_fraction": float(hit.mean())}


def mirror_transfer(geometry: DeviceGeometry, optics: DeviceOptics | None, theta, *,
                    bsdf=None) -> np.ndarray:
    """Radiance arriving at F from direction θ per unit collimated irradiance, K(θ) [1/sr].

    A collimated beam of perpendicular irradiance E⊥ [W/m²] hits the mirror at R = Φ(ω)
    (eq. 5) at incidence θ/2; the mirror sends L(R → F) = f_r(R; beam, R→F)·cos(θ/2)·E⊥
    toward F. For the object point at F every mirror point is at its specular peak, so
    L(ω) = K(θ)·E⊥·T(Φ(ω)) with T the projector image; for GGX,
    K(θ) ≈ F_Al(θ/2)·G₂/(4π·α²·cos(θ/2)). K is evaluated here with Mitsuba's own BSDF of the
    mirror (``mi.BSDF.eval`` returns f_r times the cosine of the light direction), so it is
    the transfer the renderers see, Fresnel term and shadowing included. ``bsdf``: a
    mirror ``mi.BSDF`` to use instead of ``optics.mirror_bsdf()``.
    """
    from ..runtime import dr, mi
    th = np.atleast_1d(np.asarray(theta, dtype=np.float64))
    f = geometry.focal_length_mm
    rho = 2 * f * np.tan(th / 2)
    z = geometry.mirror_z(rho)
    p = np.stack([rho, np.zeros_like(rho), z], 0)
    n = -np.stack([rho / (2 * f), np.zeros_like(rho), np.ones_like(rho)], 0)
    n /= np.linalg.norm(n, axis=0)
    to_f = -p / np.linalg.norm(p, axis=0)
    if bsdf is None:
        bsdf = mi.load_dict(optics.mirror_bsdf())
    si = dr.zeros(mi.SurfaceInteraction3f, th.size)
    si.p = mi.Point3f(p.astype(np.float32))
    si.n = mi.Normal3f(n.astype(np.float32))
    si.sh_frame = mi.Frame3f(si.n)
    si.wi = si.to_local(mi.Vector3f(to_f.astype(np.float32)))
    wo = si.to_local(mi.Vector3f(0.0, 0.0, -1.0))
    val = bsdf.eval(mi.BSDFContext(), si, wo)
    return np.array(val, dtype=np.float64).reshape(-1)


def scaled_optics(optics: DeviceOptics, geometry: DeviceGeometry) -> DeviceOptics:
    """``optics`` resized for a mirror of another focal length: lens radius 1.05 × rim and
    lens focal length 3 × rim (the default's ratios: same projector field of view)."""
    rim = geometry.rim_radius_mm
    return dataclasses.replace(optics, lens_radius_mm=1.05 * rim, lens_focal_length_mm=3.0 * rim)
