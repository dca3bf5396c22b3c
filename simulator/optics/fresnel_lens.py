"""A faceted PMMA Fresnel collimating lens as a closed mesh, traced through Mitsuba.

What an ideal thin lens hides: the device rung's lens turns the projector's diverging rays into
axial ones. A real Fresnel lens is a plate with a sawtooth face of concentric *flat* conical
facets and (here exactly vertical) draft walls; this module builds that solid, designs every
facet by Snell's law, traces rays through the Mitsuba mesh and measures the residual angular
error, the stray light of the draft walls and the Fresnel transmittance.

Conventions. Lengths in [mm], angles in [rad] unless named ``*_deg``; optical axis +z. The
projector's centre of projection P is on the axis at ``z_P = z_lens − f_L``. The plate's base
slab (``thickness_mm`` thick, the material under the groove valleys) is centred on
``z = z_lens``; the teeth rise from it on the grooved side (depth ``p·tan α ≤ 0.35 mm`` for
p = 0.5 mm). Zones are ``[k·p, (k+1)·p]`` (the last one ends at the clear radius); facet k
has slope angle α_k to the plate and falls from its thick inner edge to the valley at its outer
edge, where a vertical wall steps up to facet k+1 (thickness decreases outward, as for a
convex lens).

Design equations (ray from P through the facet's centre radius r_c, angle θ to the axis in air;
n = PMMA index; facet normal N = (sin α, 0, ±cos α) in the meridional plane):

* ``groove_side="exit"`` (default; flat face toward P, grooves away): the flat face refracts
  to ``sin θ_g = sin θ / n``; the exit facet must send it along +z, so ``N ∥ n·d_g − ẑ`` and
  ``tan α = sin θ / (√(n² − sin²θ) − 1)``. θ is found so that the ray refracted at the flat
  face meets the facet exactly at its centre (r_c, z_c) (fixed point over z_c).
* ``groove_side="entrance"`` (grooves toward P): the facet must refract straight into +z, so
  ``N ∥ d − n·ẑ`` and ``tan α = sin θ / (n − cos θ)``; the flat exit face passes it unchanged.

Residual errors of the faceted surface (paraxially; traced in :func:`trace_lens`):

* meridional (pitch): a facet has one slope, the ideal profile a curved one. A ray at radius r
  through facet k leaves at ``ε_r ≈ (r − r_c)/f_L`` (a thin prism deviates by a constant
  angle, the ray angle varies as r/f_L). With r uniform over the facet, ``|ε_r|`` is uniform on
  ``[0, p/(2 f_L)]``: median ``p/(4 f_L)``, maximum ``p/(2 f_L)`` (0.024° and 0.048° for
  p = 0.5 mm); linear in p.
* sagittal (segments): conical facets are flat radially, so the only tessellation error is
  azimuthal. Each of the ``segments`` planar quads has the cone's normal at its centre azimuth
  φ_c; a ray at azimuth φ sees the prism rotated by δφ = φ − φ_c and leaves with a tangential
  component ``ε_t ≈ sin θ · δφ`` (|δφ| ≤ π/segments). At r = 100 mm with 256 segments that is
  up to 0.22° — larger than the pitch error of a 0.5 mm lens. (Second order: a quad through
  vertices on the circles r_k, r_{k+1} crosses mid-segment at r·cos(π/N), so it is
  1/cos(π/N) steeper than the cone: a meridional bias ≈ 0.02° at N = 64, 0.0014° at 256.)
  Triangles = 4·zones·segments (210 zones at 0.5 mm: 215 k triangles at 256 segments, 1.7 M
  at 2048), so the error ∝ 1/N costs ∝ N in memory and BVH build time; 256 keeps the
  sagittal error (median 0.067°) far below the device's angular scales (caps of δ = 15°).
* draft walls: with grooves on the exit side the rays inside the plate travel outward and
  the exit rays are nearly axial, so the vertical walls are met only by the rays that leave a
  facet near its valley with the outward error ε ≈ p/(2 f_L): a band ≈ ε·d per zone,
  fraction ≈ tan α·p/(2 f_L) locally, 0.045 % over a 100 mm aperture at p = 0.5 mm. (The walls
  also leave a dark ring ≈ d·tan θ_g wide at the start of each facet: irradiance ripple, no
  loss.) With grooves toward P every ray crossing a wall's plane between valley and tooth tip
  enters the wall: a band ≈ d·tan θ per zone, fraction ≈ tan α·tan θ ≈ (r/f_L)²/(n−1)
  locally, ≈ R²/(2 f_L²(n−1)) ≈ 11 % over R = 100 mm (:func:`draft_wall_fraction` has both
  exactly). Hence the default, although grooves toward P have the smaller angular error.

Fresnel transmittance: unpolarised power transmittance ``1 − (R_s + R_p)/2`` at each of the two
interfaces; at normal incidence ``(1 − ((n−1)/(n+1))²)² = 0.9241`` for n = 1.49. PMMA's index:
1.49 (Mitsuba's named IOR ``'acrylic glass'`` is 1.49 against ``'air'`` = 1.000277; a float is
used here, with ext_ior 1.0).
"""
from __future__ import annotations

import math
import time

import numpy as np
import trimesh

from ..errors import InputError

#: face kinds in ``mesh.metadata["face_kind"]``
FLAT, FACET, WALL, RIM = 0, 1, 2, 3
GROOVE_SIDES = ("exit", "entrance")
_EPS_MM = 2e-4  # ray restart offset [mm] (float32 spacing at 100 mm is 7.6e-6 mm)


def _validate(focal_length_mm, radius_mm, pitch_mm, thickness_mm, ior, z_mm, segments, groove_side):
    for name, v in (("focal_length_mm", focal_length_mm), ("radius_mm", radius_mm),
                    ("pitch_mm", pitch_mm), ("thickness_mm", thickness_mm)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise InputError(f"{name} must be a positive finite number [mm], got {v!r}")
    if not (isinstance(z_mm, (int, float)) and math.isfinite(z_mm)):
        raise InputError(f"z_mm must be a finite number [mm], got {z_mm!r}")
    if not (isinstance(ior, (int, float)) and 1.0 < ior < 4.0):
        raise InputError(f"ior must be a number in (1, 4), got {ior!r}")
    if pitch_mm > radius_mm:
        raise InputError(f"pitch_mm ({pitch_mm}) must not exceed radius_mm ({radius_mm})")
    if radius_mm >= focal_length_mm:
        raise InputError(f"radius_mm ({radius_mm}) must be smaller than focal_length_mm "
                         f"({focal_length_mm}): the facets would be too steep")
    if not (isinstance(segments, int) and segments >= 8):
        raise InputError(f"segments must be an integer >= 8, got {segments!r}")
    if groove_side not in GROOVE_SIDES:
        raise InputError(f"groove_side must be one of {GROOVE_SIDES}, got {groove_side!r}")
    sin_max = math.sin(math.atan(radius_mm / (focal_length_mm - thickness_mm)))
    if groove_side == "exit" and ior ** 2 - sin_max ** 2 <= 1.0:
        raise InputError(f"ior {ior} too low for an exit-side facet to collimate the rim ray")


def _theta_through(r, z, z_flat, z_p, n):
    """Angle θ [rad] of the ray from (0, 0, z_p) that, refracted at the flat face z = z_flat,
    reaches radius r at height z inside the plate (bisection of
    ``r = (z_flat − z_p)·tan θ + (z − z_flat)·tan θ_g``, ``sin θ_g = sin θ / n``)."""
    lo, hi = np.zeros_like(r), np.full_like(r, math.pi / 2 - 1e-9)
    for _ in range(60):
        th = 0.5 * (lo + hi)
        s = np.sin(th)
        below = (z_flat - z_p) * np.tan(th) + (z - z_flat) * s / np.sqrt(n * n - s * s) < r
        lo, hi = np.where(below, th, lo), np.where(below, hi, th)
    return 0.5 * (lo + hi)


def facet_design(*, focal_length_mm=300.0, radius_mm=105.0, pitch_mm=0.5, thickness_mm=2.0,
                 ior=1.49, z_mm=-20.0, groove_side="exit"):
    """Zone edges [mm], facet slopes α [rad], depths d = w·tan α [mm] (w the zone width) and the
    design rays' angles θ [rad] (their radius in the plane z_lens is f_L·tan θ).

    Each slope is exact by Snell's law for the ray from P through the facet's centre radius
    (equations in the module docstring; the centre height depends on α, solved by fixed point).
    """
    _validate(focal_length_mm, radius_mm, pitch_mm, thickness_mm, ior, z_mm, 8, groove_side)
    n, t, f = float(ior), float(thickness_mm), float(focal_length_mm)
    edges = np.arange(0.0, radius_mm, pitch_mm)
    if radius_mm - edges[-1] < 1e-6 * pitch_mm:
        edges = edges[:-1]
    edges = np.append(edges, radius_mm)
    w, rc = np.diff(edges), 0.5 * (edges[:-1] + edges[1:])
    zp = z_mm - f
    alpha = np.zeros_like(rc)
    for _ in range(12):  # fixed point over the facet's centre height
        h = 0.5 * w * np.tan(alpha)  # centre height above (exit) / below (entrance) the valley
        if groove_side == "exit":
            th = _theta_through(rc, z_mm + t / 2 + h, z_mm - t / 2, zp, n)
            s = np.sin(th)
            alpha = np.arctan(s / (np.sqrt(n * n - s * s) - 1.0))
        else:
            th = np.arctan(rc / (z_mm - t / 2 - h - zp))
            alpha = np.arctan(np.sin(th) / (n - np.cos(th)))
    return edges, alpha, w * np.tan(alpha), th


def fresnel_lens_mesh(*, focal_length_mm: float = 300.0, radius_mm: float = 105.0,
                      pitch_mm: float = 0.5, thickness_mm: float = 2.0, ior: float = 1.49,
                      z_mm: float = -20.0, segments: int = 256,
                      groove_side: str = "exit") -> trimesh.Trimesh:
    """The lens solid as a closed, watertight, outward-wound trimesh.

    Flat face (fan), sawtooth face (one planar quad per zone and segment for each conical
    facet and each vertical draft wall), outer cylinder rim. ``mesh.metadata`` holds the design
    (``face_kind``: FLAT/FACET/WALL/RIM per face, ``face_zone``, ``zone_edges_mm``,
    ``alpha_rad``, ``depth_mm``, parameters). About ``4·zones·segments`` triangles (215 k for
    the defaults).
    """
    _validate(focal_length_mm, radius_mm, pitch_mm, thickness_mm, ior, z_mm, segments, groove_side)
    edges, alpha, depth, theta = facet_design(focal_length_mm=focal_length_mm, radius_mm=radius_mm,
                                       pitch_mm=pitch_mm, thickness_mm=thickness_mm, ior=ior,
                                       z_mm=z_mm, groove_side=groove_side)
    K, N, s = len(alpha), segments, (1.0 if groove_side == "exit" else -1.0)
    zv, zf = z_mm + s * thickness_mm / 2, z_mm - s * thickness_mm / 2  # valleys, flat face
    ph = np.arange(N) * 2 * math.pi / N
    c, sn = np.cos(ph), np.sin(ph)

    verts, faces, kind, zone, hint = [], [], [], [], []

    def ring(r, z):  # N vertices on a circle (one vertex at r = 0); returns their indices
        start = sum(len(v) for v in verts)
        pts = np.array([[0.0, 0.0, z]]) if r == 0 else np.stack([r * c, r * sn, np.full(N, z)], 1)
        verts.append(pts)
        return np.arange(start, start + N) if r > 0 else np.full(N, start)

    def band(a, b, k, zi, h):  # quads between index rings a and b (a fan where one is a point)
        a1, b1 = np.roll(a, -1), np.roll(b, -1)
        for tri, ok in ((np.stack([a, b, b1], 1), b[0] != b[1]),
                        (np.stack([a, b1, a1], 1), a[0] != a[1])):
            if ok:
                faces.append(tri)
                kind.append(np.full(N, k))
                zone.append(np.full(N, zi))
                hint.append(np.broadcast_to(h, (N, 3)))  # a direction out of the solid

    radial = np.stack([c + np.roll(c, -1), sn + np.roll(sn, -1), np.zeros(N)], 1)  # mid-segment
    prev_lo = None
    for k in range(K):
        hi = ring(edges[k], zv + s * depth[k])  # facet k's thick inner edge
        lo = ring(edges[k + 1], zv)  # its outer edge at the valley
        if prev_lo is not None:
            band(prev_lo, hi, WALL, k, -radial)  # vertical wall at r_k faces the axis
        band(hi, lo, FACET, k, np.array([0.0, 0.0, s]))
        prev_lo = lo
    bottom = ring(edges[-1], zf)
    band(prev_lo, bottom, RIM, K - 1, radial)
    band(ring(0.0, zf), bottom, FLAT, -1, np.array([0.0, 0.0, -s]))

    v, fc = np.concatenate(verts), np.concatenate(faces)
    h = np.concatenate(hint)
    nrm = np.cross(v[fc[:, 1]] - v[fc[:, 0]], v[fc[:, 2]] - v[fc[:, 0]])
    flip = np.einsum("ij,ij->i", nrm, h) < 0  # orient every face outward
    fc[flip] = fc[flip][:, ::-1]
    mesh = trimesh.Trimesh(v, fc, process=False)
    mesh.metadata.update(
        face_kind=np.concatenate(kind), face_zone=np.concatenate(zone), zone_edges_mm=edges,
        alpha_rad=alpha, depth_mm=depth, theta_design_rad=theta,
        focal_length_mm=float(focal_length_mm), radius_mm=float(radius_mm),
        pitch_mm=float(pitch_mm), thickness_mm=float(thickness_mm), ior=float(ior),
        z_mm=float(z_mm), segments=N, groove_side=groove_side,
        projector_z_mm=float(z_mm - focal_length_mm))
    return mesh


def lens_shape(mesh: trimesh.Trimesh | None = None, **lens_kwargs):
    """The lens as a Mitsuba mesh (``mi.Mesh``) with a smooth ``dielectric`` BSDF.

    ``int_ior`` = the design's PMMA index, ``ext_ior`` = 1.0; face normals only (flat facets).
    Pass a mesh from :func:`fresnel_lens_mesh` or its keyword parameters, not both.
    """
    from ..runtime import mi
    if mesh is None:
        mesh = fresnel_lens_mesh(**lens_kwargs)
    elif lens_kwargs:
        raise InputError(f"pass a mesh or lens parameters, not both (got {sorted(lens_kwargs)})")
    if "ior" not in mesh.metadata:
        raise InputError("mesh must come from fresnel_lens_mesh (its metadata holds the design)")
    v = np.asarray(mesh.vertices, np.float32)
    fcs = np.asarray(mesh.faces, np.uint32)
    props = mi.Properties()
    props["bsdf"] = mi.load_dict({"type": "dielectric", "int_ior": mesh.metadata["ior"],
                                  "ext_ior": 1.0})
    m = mi.Mesh("fresnel_lens", v.shape[0], fcs.shape[0], props=props, has_vertex_normals=False)
    params = mi.traverse(m)
    params["vertex_positions"] = mi.Float(v.ravel())
    params["faces"] = mi.UInt32(fcs.ravel())
    params.update()
    return m


def draft_wall_fraction(mesh: trimesh.Trimesh, *, aperture_mm: float = 100.0) -> float:
    """Analytic fraction of rays (uniform over the aperture disk at z_lens) that meet a draft wall.

    ``"entrance"``: a straight ray from P crosses the wall plane r = r_k at a height between the
    valley z_v and the tooth tip z_v − d_k iff its radius at z_lens lies in
    ``[r_k·f/(z_v − z_P), r_k·f/(z_v − d_k − z_P)]`` (≈ d_k·tan θ wide); those bands' area.

    ``"exit"``: the rays leave a flat facet with the meridional error ε > 0 (outward) near its
    outer (valley) edge; one leaving at a distance x from the wall of depth d_{k+1} meets it iff
    ``x < d·tan ε / (1 + tan α·tan ε)``, ε = α − asin(n·sin(α − θ_g)) for the ray through the
    valley corner. First order in ε (≈ p/2f): a band ≈ p·d/(2f) per zone, 0.2 % for p = 2 mm.
    """
    md = mesh.metadata
    f, zp, n, t, z = (md[k] for k in ("focal_length_mm", "projector_z_mm", "ior", "thickness_mm",
                                      "z_mm"))
    r, d = md["zone_edges_mm"][1:-1], md["depth_mm"][1:]
    if md["groove_side"] == "entrance":
        zv = z - t / 2
        lo = r * f / (zv - zp)
        hi = r * f / (zv - d - zp)
    else:
        th = _theta_through(r, z + t / 2, z - t / 2, zp, n)  # ray through the valley corner
        a, thg = md["alpha_rad"][:-1], np.arcsin(np.sin(th) / n)
        eps = a - np.arcsin(n * np.sin(a - thg))
        x = d * np.tan(eps) / (1 + np.tan(a) * np.tan(eps))  # lost band in exit radius
        # at the flat face the band is (1 + tan α·tan θ_g) wider (the tilted facet compresses
        # the beam); at z_lens it scales with the corner ray's radius there
        lo = f * np.tan(th)
        hi = lo * (1 + np.maximum(x, 0) * (1 + np.tan(a) * np.tan(thg)) / r)
        lo, hi = lo - (hi - lo), lo
    keep = lo < aperture_mm
    return float(np.sum(np.minimum(hi[keep], aperture_mm) ** 2 - lo[keep] ** 2) / aperture_mm ** 2)


def _fresnel_t(cos_i, eta):
    """Unpolarised power transmittance and refracted cosine; ``eta = n_i/n_t``; T = 0 for TIR."""
    with np.errstate(invalid="ignore", divide="ignore"):
        return _fresnel_t_(cos_i, eta)


def _fresnel_t_(cos_i, eta):
    sin2_t = eta * eta * (1.0 - cos_i * cos_i)
    tir = sin2_t >= 1.0
    cos_t = np.sqrt(np.clip(1.0 - sin2_t, 0.0, 1.0))
    rs = ((eta * cos_i - cos_t) / (eta * cos_i + cos_t)) ** 2
    rp = ((eta * cos_t - cos_i) / (eta * cos_t + cos_i)) ** 2
    return np.where(tir, 0.0, 1.0 - 0.5 * (rs + rp)), cos_t, tir


def trace_lens(mesh: trimesh.Trimesh | None = None, *, n_rays: int = 20000,
               aperture_mm: float = 100.0, seed: int = 0, bins: int = 10,
               max_interactions: int = 8, targets_mm: np.ndarray | None = None,
               **lens_kwargs) -> dict:
    """Trace rays from the projector point through the Mitsuba lens mesh.

    Targets are uniform over the disk r ≤ ``aperture_mm`` in the plane z = z_lens (stratified in
    r², so that thin lost bands are counted with little noise), or the given ``targets_mm``
    (n × 2 points (x, y) in that plane; then ``n_rays`` is ignored). At every
    intersection the ray refracts by Snell's law about Mitsuba's geometric normal ``si.n``
    (outward by the winding; total internal reflection reflects); the reflected Fresnel part is
    dropped and the unpolarised transmittance multiplied in. A ray is *intended* when it meets
    exactly two surfaces, the entrance face (flat, or a facet for ``"entrance"``) and the exit
    face (a facet, or flat), without TIR; others (draft walls, rim, TIR) are lost/stray.

    Per ray: ``radius_mm`` (target radius), ``phi`` [rad], ``error_deg`` (exit direction to +z),
    ``meridional_deg``/``sagittal_deg`` (its signed components, +outward / +counter-clockwise),
    ``intended``, ``transmittance`` (product over the interfaces met), ``path`` (face kinds met,
    −1 after the ray left). ``summary``: error
    median/p90/max over intended rays [deg], ``lost_fraction``, ``mean_transmittance``,
    ``transmittance_vs_radius`` (bin edges [mm] and means), timings [s].

    What the faceted lens does against the ideal one, traced for pitches and facet counts,
    is recorded in docs/benchmarks.md ("The faceted Fresnel lens"): the meridional median is
    p/(4 f_L), the sagittal median ∝ 1/N and the lost rays ∝ p, as derived above; grooves
    toward P give a smaller meridional error but send a tenth of the light into the draft
    walls.
    """
    from ..runtime import mi
    if not (isinstance(n_rays, int) and n_rays >= 1):
        raise InputError(f"n_rays must be a positive integer, got {n_rays!r}")
    if not (isinstance(max_interactions, int) and max_interactions >= 2):
        raise InputError(f"max_interactions must be an integer >= 2, got {max_interactions!r}")
    if not (isinstance(bins, int) and bins >= 1):
        raise InputError(f"bins must be a positive integer, got {bins!r}")
    t0 = time.perf_counter()
    if mesh is None:
        mesh = fresnel_lens_mesh(**lens_kwargs)
    elif lens_kwargs:
        raise InputError(f"pass a mesh or lens parameters, not both (got {sorted(lens_kwargs)})")
    md = mesh.metadata
    if not (isinstance(aperture_mm, (int, float)) and 0 < aperture_mm <= md["radius_mm"]):
        raise InputError(f"aperture_mm must be in (0, radius_mm = {md['radius_mm']}], "
                         f"got {aperture_mm!r}")
    t1 = time.perf_counter()
    scene = mi.load_dict({"type": "scene", "lens": lens_shape(mesh)})
    t2 = time.perf_counter()

    n_glass, kinds = md["ior"], md["face_kind"]
    rng = np.random.default_rng(seed)
    if targets_mm is None:
        u = (rng.permutation(n_rays) + rng.uniform(0, 1, n_rays)) / n_rays  # stratified in r²
        rad = aperture_mm * np.sqrt(u)
        phi = rng.uniform(0, 2 * math.pi, n_rays)
    else:
        xy = np.asarray(targets_mm, float).reshape(-1, 2)
        rad, phi, n_rays = np.hypot(xy[:, 0], xy[:, 1]), np.arctan2(xy[:, 1], xy[:, 0]), len(xy)
        if not np.all(rad <= md["radius_mm"]):
            raise InputError(f"targets_mm must lie within radius_mm = {md['radius_mm']}")
    p0 = np.array([0.0, 0.0, md["projector_z_mm"]])
    d = np.stack([rad * np.cos(phi), rad * np.sin(phi), np.full(n_rays, md["focal_length_mm"])], 1)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    ray = mi.Ray3f(mi.Point3f(*map(float, p0)), mi.Vector3f(d.T.astype(np.float32)))
    active = np.ones(n_rays, bool)
    trans = np.ones(n_rays)
    path = np.full((n_rays, max_interactions), -1)  # face kind met at each interaction
    tir_any = np.zeros(n_rays, bool)
    for i in range(max_interactions):
        si = scene.ray_intersect(ray)
        hit = np.array(si.is_valid()) & active
        active = hit
        if not hit.any():
            break
        nrm = np.array(si.n).T.astype(np.float64)
        path[hit, i] = kinds[np.array(si.prim_index)[hit]]
        cos_d = np.sum(d * nrm, 1)
        entering = cos_d < 0
        eta = np.where(entering, 1.0 / n_glass, n_glass)
        nf = np.where(entering[:, None], nrm, -nrm)  # normal on the incident side
        cos_i = np.abs(cos_d)
        t_f, cos_t, tir = _fresnel_t(cos_i, eta)
        refr = eta[:, None] * d + (eta * cos_i - cos_t)[:, None] * nf
        refl = d + 2 * cos_i[:, None] * nf
        new_d = np.where(tir[:, None], refl, refr)
        new_d /= np.linalg.norm(new_d, axis=1, keepdims=True)
        d = np.where(hit[:, None], new_d, d)
        trans = np.where(hit, trans * t_f, trans)
        tir_any |= hit & tir
        # own offset along the new direction: si.spawn_ray's (≈ 1e-4·|p| ≈ 0.01 mm along the
        # normal) would jump across the valley corners, where facets meet the walls
        o = np.where(hit[:, None], np.array(si.p).T + _EPS_MM * d, 0.0)
        ray = mi.Ray3f(mi.Point3f(o.T.astype(np.float32)), mi.Vector3f(d.T.astype(np.float32)))
    t3 = time.perf_counter()

    entry, exit_ = (FLAT, FACET) if md["groove_side"] == "exit" else (FACET, FLAT)
    two = (path[:, 0] == entry) & (path[:, 1] == exit_) & ~tir_any
    intended = two & ((path[:, 2] == -1) if max_interactions > 2 else True) & ~active
    e_r = np.stack([np.cos(phi), np.sin(phi), np.zeros(n_rays)], 1)
    e_t = np.stack([-np.sin(phi), np.cos(phi), np.zeros(n_rays)], 1)
    err = np.degrees(np.arctan2(np.hypot(d[:, 0], d[:, 1]), d[:, 2]))
    mer = np.degrees(np.arctan2(np.sum(d * e_r, 1), d[:, 2]))
    sag = np.degrees(np.arctan2(np.sum(d * e_t, 1), d[:, 2]))
    err[active], mer[active], sag[active] = np.nan, np.nan, np.nan  # never left the plate

    edges = np.linspace(0.0, aperture_mm, bins + 1)
    b = np.clip(np.digitize(rad, edges) - 1, 0, bins - 1)
    t_bin = np.array([trans[intended & (b == j)].mean() if np.any(intended & (b == j)) else np.nan
                      for j in range(bins)])
    e_ok = err[intended]
    summary = {
        "median_error_deg": float(np.median(e_ok)) if e_ok.size else math.nan,
        "p90_error_deg": float(np.percentile(e_ok, 90)) if e_ok.size else math.nan,
        "max_error_deg": float(e_ok.max()) if e_ok.size else math.nan,
        "median_meridional_deg": float(np.median(np.abs(mer[intended]))) if e_ok.size else math.nan,
        "median_sagittal_deg": float(np.median(np.abs(sag[intended]))) if e_ok.size else math.nan,
        "lost_fraction": float(1.0 - intended.mean()),
        "mean_transmittance": float(trans[intended].mean()) if e_ok.size else math.nan,
        "transmittance_vs_radius": {"edges_mm": edges, "mean": t_bin},
        "triangles": int(len(mesh.faces)),
        "time_build_mesh_s": t1 - t0, "time_scene_s": t2 - t1, "time_trace_s": t3 - t2,
    }
    return {"radius_mm": rad, "phi": phi, "error_deg": err, "meridional_deg": mer,
            "sagittal_deg": sag, "intended": intended, "transmittance": trans,
            "path": path, "summary": summary, "mesh": mesh}
