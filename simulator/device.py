"""The device's optics as meshes: the paraboloid mirror with centre hole and rim (eq. 3).

(First part of the device rung: geometry and its validation by ray tracing through Mitsuba.
The lens, projector emitter, rough mirror and light tracing come with the device scene.)

The mirror ``z = f − r²/(4f)`` for r in [r_hole, r_rim] is tessellated on rings × segments
with *analytic* vertex normals ``n ∝ −(x/2f, y/2f, 1)`` (pointing toward F, the reflecting
side), so Mitsuba interpolates the true normal field across each flat triangle. Lengths in
[mm].
"""
from __future__ import annotations

import math

import numpy as np
import trimesh

from .geometry import DeviceGeometry, direction


def paraboloid_mesh(geometry: DeviceGeometry, *, rings: int = 160, segments: int = 256):
    """Trimesh of the mirror between hole and rim, with analytic vertex normals."""
    if not (isinstance(rings, int) and rings >= 2 and isinstance(segments, int) and segments >= 8):
        raise ValueError("rings must be an integer >= 2 and segments an integer >= 8")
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
    faces = []
    for i in range(rings - 1):
        for j in range(segments):
            a = i * segments + j
            b = i * segments + (j + 1) % segments
            c, d = a + segments, b + segments
            faces += [[a, b, c], [b, d, c]]  # winding: geometric normal toward F too
    mesh = trimesh.Trimesh(verts, np.array(faces), vertex_normals=n, process=False)
    return mesh


def mirror_shape(geometry: DeviceGeometry, *, rings: int = 160, segments: int = 256,
                 bsdf: dict | None = None):
    """The mirror as a Mitsuba mesh (``mi.Mesh``) with its analytic vertex normals."""
    from .runtime import mi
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
    from .runtime import mi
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
    err = np.degrees(np.arccos(np.clip(np.sum(arrive * expect, 1), -1, 1)))
    # distance of the reflected line from F (origin)
    miss = np.linalg.norm(np.cross(p, refl), axis=1)
    return {"theta": th[hit], "error_deg": err[hit], "miss_mm": miss[hit],
            "hit_fraction": float(hit.mean())}
