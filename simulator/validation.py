"""Checks of the device rung: Φ through lens and mirror, field homogeneity, parallax, and the
calibration against the distant rung (``catadioptric validate-geometry`` charts them).

Every function renders or traces the Mitsuba scene of :class:`catadioptric.simulator.scene.DeviceScene`
(or its parts); none uses a closed form for what it checks. Lengths [mm], angles [deg] in
the returned dictionaries, radiance [W/(sr·m²)] relative (calibrated unit radiance at F = 1).
"""
from __future__ import annotations

import math

import numpy as np

from .calibration import lambertian_cap_radiance
from .device import DeviceOptics
from .errors import InputError
from .geometry import DeviceGeometry, angle_between, angle_to_axis, direction
from .patterns import BasisPatterns, Pattern, uniform_pattern
from .runtime import mi


def probe_shapes(radius_mm: float, *, albedo: float = 1.0, tilt_deg: float = 0.0) -> dict:
    """A Lambertian disk of ``radius_mm`` at F facing +z (tilted about the y axis toward +x
    by ``tilt_deg``). A radius ≤ the hole radius casts no shadow on the beam."""
    tw = (mi.ScalarTransform4f().rotate([0, 1, 0], tilt_deg)
          @ mi.ScalarTransform4f().scale([radius_mm, radius_mm, 1.0]))
    return {"probe": {"type": "disk", "to_world": tw,
                      "bsdf": {"type": "diffuse",
                               "reflectance": {"type": "uniform", "value": float(albedo)}}}}


def trace_projector_rays(geometry: DeviceGeometry, optics: DeviceOptics, *,
                         n_rays: int = 20000, theta_max_deg: float = 89.0,
                         seed: int = 0) -> dict:
    """Rays from the projector's centre of projection through the ideal lens (its Mitsuba
    BSDF) and off the mirror mesh; the direction in which each arrives at F is compared with
    Φ⁻¹ of the lens-plane point it was aimed at (eq. 5). A projector pixel at normalised
    image coordinate (u, v) is aimed at (x, y) = f_L·(u, v).

    Returns ``theta`` [rad], ``error_deg``, ``miss_mm`` (distance of the reflected ray from
    F), ``axial_error_deg`` (the ray after the lens against +z), ``hit_fraction``.
    """
    from . import lens as lens_plugin
    from .device import mirror_shape
    lens_plugin.register()
    rng = np.random.default_rng(seed)
    th = rng.uniform(geometry.theta_min + 1e-6, math.radians(theta_max_deg), n_rays)
    ph = rng.uniform(0, 2 * math.pi, n_rays)
    rho, _ = geometry.phi(th, ph)
    fl, zl = optics.lens_focal_length_mm, optics.lens_z_mm
    scene = mi.load_dict({
        "type": "scene",
        "mirror": mirror_shape(geometry, rings=optics.mirror_rings,
                               segments=optics.mirror_segments),
        "lens": {"type": "disk", "to_world": mi.ScalarTransform4f().translate([0, 0, zl])
                 @ mi.ScalarTransform4f().scale(optics.lens_radius_mm),
                 "bsdf": {"type": lens_plugin.PLUGIN, "focal_length": fl}}})
    o = np.array([0.0, 0.0, optics.projector_z_mm()])
    aim = np.stack([rho * np.cos(ph), rho * np.sin(ph), np.full(n_rays, fl)], 0)
    aim /= np.linalg.norm(aim, axis=0)
    ray = mi.Ray3f(mi.Point3f(*[float(v) for v in o]), mi.Vector3f(aim.astype(np.float32)))
    si = scene.ray_intersect(ray)
    ok = np.array(si.is_valid())
    bs, _ = si.bsdf().sample(mi.BSDFContext(), si, 0.5, mi.Point2f(0.5, 0.5))
    d1 = si.to_world(bs.wo)
    d1_np = np.array(d1).T.astype(np.float64)  # float32 components, measured in float64
    axial = np.degrees(angle_to_axis(d1_np))
    si2 = scene.ray_intersect(si.spawn_ray(d1))
    ok &= np.array(si2.is_valid())
    nrm = np.array(si2.sh_frame.n).T.astype(np.float64)
    p = np.array(si2.p).T.astype(np.float64)
    d = d1_np
    refl = d - 2 * np.sum(nrm * d, 1)[:, None] * nrm
    refl /= np.linalg.norm(refl, axis=1, keepdims=True)
    err = np.degrees(angle_between(-refl, direction(th, ph)))
    miss = np.linalg.norm(np.cross(p, refl), axis=1)
    return {"theta": th[ok], "error_deg": err[ok], "miss_mm": miss[ok],
            "axial_error_deg": axial[ok], "hit_fraction": float(ok.mean())}


def field_profile(geometry: DeviceGeometry, optics: DeviceOptics, *, radius_mm: float = 13.0,
                  resolution: int = 64, spp: int = 64, samples: int = 4, seed: int = 0,
                  object_radius_mm: float = 10.0) -> dict:
    """Irradiance on a white Lambertian disk at F under the calibrated uniform pattern,
    against the distance r from F (the focus spot and the field homogeneity).

    Rendered from the camera side (:class:`catadioptric.simulator.render.Renderer`, ``method="camera_side"``).
    The disk's radius is ``radius_mm`` ≤ the hole radius, so it casts no shadow on the beam.
    Returns ``r_mm`` (bin centres, 0.5 mm bins), ``relative`` E(r)/E(0), ``spot_fwhm_mm``
    (diameter where E falls to half, or None if it does not within ``radius_mm``),
    ``relative_at_object_edge`` (at ``object_radius_mm``; E(0) from a quadratic fit within
    3 mm), and ``efficiency`` — the fraction
    of the projector's power that lands within ``object_radius_mm`` of F.
    """
    from .render import Renderer
    from .scene import DeviceScene
    radius_mm = min(radius_mm, geometry.hole_radius_mm)
    if radius_mm < object_radius_mm:
        raise InputError(f"the probe disk (≤ hole radius {geometry.hole_radius_mm:g} mm) must "
                         f"cover the object radius {object_radius_mm:g} mm")
    basis = BasisPatterns.regular(geometry, m=1, delta_deg=1.0)  # unused by the uniform pattern
    scene = DeviceScene(probe_shapes(radius_mm), basis, geometry=geometry, optics=optics,
                        resolution=resolution, field_mm=2 * radius_mm)
    img = Renderer(scene, spp=spp, seed=seed, emitter_samples=samples,
                   method="camera_side").render_one(uniform_pattern())
    pts = scene.pixel_points(1)[:, :, 0, :]
    r = np.hypot(pts[..., 0], pts[..., 1])
    irr = math.pi * img  # white Lambertian: E = π·L
    edges = np.arange(0.0, radius_mm + 1e-9, 0.5)
    # a bin that no pixel centre falls in (a coarse image) takes its neighbours' value
    prof = np.array([irr[(r >= a) & (r < b)].mean() if np.any((r >= a) & (r < b)) else np.nan
                     for a, b in zip(edges[:-1], edges[1:])])
    centres_all = 0.5 * (edges[:-1] + edges[1:])
    ok = np.isfinite(prof)
    prof = np.interp(centres_all, centres_all[ok], prof[ok])
    # E(0) from a fit E0 + c·r² over r < 3 mm (the fall-off is quadratic near F; a plain
    # mean over a small disk would be biased at small α and noisy at large)
    near = r < 3.0
    A = np.stack([np.ones(near.sum()), r[near] ** 2], 1)
    centre = float(np.linalg.lstsq(A, irr[near], rcond=None)[0][0])
    rel = prof / centre
    pix_area = (2 * radius_mm / resolution) ** 2
    proj = scene.projector_image(uniform_pattern())
    beam_power = scene.calibration.beam_irradiance * proj.sum() * scene.raster.pixel_mm ** 2
    p_obj = irr[r <= object_radius_mm].sum() * pix_area
    below = np.flatnonzero(rel < 0.5)
    centres = 0.5 * (edges[:-1] + edges[1:])
    return {"r_mm": centres.round(3).tolist(), "relative": rel.round(5).tolist(),
            "irradiance_centre": centre,
            "spot_fwhm_mm": float(2 * centres[below[0]]) if below.size else None,
            "relative_at_object_edge": float(np.interp(object_radius_mm, centres, rel)),
            "min_relative_within_object": float(rel[centres <= object_radius_mm].min()),
            "efficiency": float(p_obj / beam_power)}


def scaled_optics(optics: DeviceOptics, geometry: DeviceGeometry) -> DeviceOptics:
    """``optics`` resized for a mirror of another focal length: lens radius 1.05 × rim and
    lens focal length 3 × rim (the default's ratios: same projector field of view)."""
    import dataclasses
    rim = geometry.rim_radius_mm
    return dataclasses.replace(optics, lens_radius_mm=1.05 * rim, lens_focal_length_mm=3.0 * rim)


def parallax(geometry: DeviceGeometry, *, radii_mm=(0, 2, 4, 6, 8, 10), n_dirs: int = 4000,
             seed: int = 0) -> dict:
    """Angle between the requested direction ω and the direction from which the light of
    Φ(ω) actually arrives at a point x at distance r from F in the object plane, over ω in
    the band (x on the +x axis; the device is rotationally symmetric). Exact geometry: light
    of projector point Φ(ω) arrives at x from the mirror point R(Φ(ω)) (eq. 3), i.e. from
    (R − x)/|R − x|. Returns per radius the max, RMS and 90th percentile [deg]."""
    rng = np.random.default_rng(seed)
    u = rng.uniform(math.cos(geometry.theta_max), math.cos(geometry.theta_min), n_dirs)
    th = np.arccos(u)
    ph = rng.uniform(0, 2 * math.pi, n_dirs)
    rho, _ = geometry.phi(th, ph)
    R = np.stack([rho * np.cos(ph), rho * np.sin(ph), geometry.mirror_z(rho)], 1)
    w = direction(th, ph)
    out = {"r_mm": [], "max_deg": [], "rms_deg": [], "p90_deg": []}
    for r in radii_mm:
        v = R - np.array([r, 0.0, 0.0])
        v /= np.linalg.norm(v, axis=1, keepdims=True)
        a = np.degrees(angle_between(v, w))
        out["r_mm"].append(float(r))
        out["max_deg"].append(float(a.max()))
        out["rms_deg"].append(float(np.sqrt(np.mean(a ** 2))))
        out["p90_deg"].append(float(np.percentile(a, 90)))
    return out


def _probe_means(scene, render, patterns, radius_mm):
    """Mean radiance over the pixels that lie wholly on the probe (corners included)."""
    pts = scene.pixel_points(1)[:, :, 0, :]
    half_diag = math.sqrt(0.5) * scene.field_mm / scene.resolution
    inside = np.hypot(pts[..., 0], pts[..., 1]) + half_diag <= radius_mm
    return np.array([render(p)[inside].mean() for p in patterns])


def raster_cap_radiance(scene, patterns, albedo: float = 1.0) -> np.ndarray:
    """What a Lambertian probe at F reflects under each pattern *as the projector raster
    holds it*: ρ/π·Σ_p T_p·cos θ_p·dω_p with dω_p = A_px·cos⁴(θ_p/2)/f² (the inverse of the
    projection Jacobian, :func:`catadioptric.simulator.geometry.projection_jacobian`), T_p the raster's
    coverage of pixel p and θ_p = Φ⁻¹ of its centre. With the calibration, pixel p sends
    radiance T_p to F; this removes the raster's discretisation (pixel coverage by s×s
    supersampling) from a comparison with the distant rung's closed form."""
    from .geometry import projection_jacobian
    r = scene.raster
    n = r.shape[0]
    c = -r.half_width_mm + (np.arange(n) + 0.5) * r.pixel_mm
    yy, xx = np.meshgrid(c, c, indexing="ij")
    theta, _ = scene.geometry.phi_inverse(np.hypot(xx, yy), 0.0)
    w = np.cos(theta) * r.pixel_mm ** 2 / projection_jacobian(theta,
                                                             scene.geometry.focal_length_mm)
    return np.array([albedo / math.pi * float(np.sum(r.image(p) * w)) for p in patterns])


def calibration_check(geometry: DeviceGeometry, optics: DeviceOptics, basis: BasisPatterns, *,
                      method: str = "camera", probe_radius_mm: float = 0.5,
                      resolution: int = 8, spp: int = 256, seeds=(1, 2),
                      caps=None, calibration=None, mirror_scatters=None) -> dict:
    """Radiance of a Lambertian probe at F under each calibrated basis cap on the device rung,
    divided by the distant rung's ρ/π·∫_cap cos θ dω (closed form; the distant renderers
    match it, ``tests/test_lambert.py``). ``method``: ``"camera"`` (camera-side renderer)
    or ``"ptracer"`` (light tracing through projector, lens and mirror; spp = light paths
    per pixel). Both follow ``optics.mirror_bounces`` scattering events (``mirror_scatters``
    overrides it for the camera side: 1 = single mirror scatter, what the calibration
    corrects; more adds the mirror's interreflection, which it cannot). The seeds (≥ 2) give the noise: ``se`` is the standard error of the mean
    ratio per cap (n − 1 degrees of freedom), ``se_pooled`` its RMS over the caps (outer
    caps are noisier than inner ones). The probe radius is small so that the field fall-off
    (second order in r; parallax cancels to first order on a disk centred at F) stays below
    the noise; its size is reported.
    """
    from .patterns import basis_series
    from .render import Renderer
    from .scene import DeviceScene
    if method not in ("camera", "ptracer"):
        raise InputError(f"method must be 'camera' or 'ptracer', got {method!r}")
    if len(seeds) < 2:
        raise InputError("calibration_check needs at least two seeds for its noise estimate")
    scene = DeviceScene(probe_shapes(probe_radius_mm), basis, geometry=geometry,
                        optics=optics, resolution=resolution, field_mm=2 * probe_radius_mm,
                        calibration=calibration)
    caps = list(range(basis.m)) if caps is None else list(caps)
    pats = [basis_series(basis)[j] for j in caps]
    ref = lambertian_cap_radiance(basis, 1.0)[caps]
    ref_raster = raster_cap_radiance(scene, pats)
    ratios = []
    for s in seeds:
        if method == "camera":
            r = Renderer(scene, spp=spp, seed=s, emitter_samples=4,
                         mirror_scatters=mirror_scatters, method="camera_side")
        else:
            r = Renderer(scene, spp=spp, seed=s)
        ratios.append(_probe_means(scene, r.render_one, pats, probe_radius_mm) / ref)
    ratios = np.array(ratios)
    mean = ratios.mean(0)
    se = ratios.std(0, ddof=1) / math.sqrt(len(seeds))  # per cap, n − 1 degrees of freedom
    pooled = float(np.sqrt(np.mean(se ** 2)))
    return {"method": method, "caps": caps, "ratio": mean.round(6).tolist(),
            "relative_difference": (mean - 1).round(6).tolist(),
            "max_abs_relative_difference": float(np.abs(mean - 1).max()),
            "relative_difference_vs_raster": (mean * ref / ref_raster - 1).round(6).tolist(),
            "raster_vs_closed_form": (ref_raster / ref - 1).round(6).tolist(),
            "se": se.round(7).tolist(), "se_pooled": pooled, "probe_radius_mm": probe_radius_mm, "spp": spp,
            "resolution": resolution, "seeds": list(seeds),
            "mirror_scatters": (mirror_scatters or optics.mirror_bounces) if method == "camera"
            else optics.mirror_bounces,
            "theta_deg": np.degrees(basis.theta[caps]).round(3).tolist()}


def lit_side(geometry: DeviceGeometry, optics: DeviceOptics, basis: BasisPatterns, *,
             method: str = "camera", tilt_deg: float = 30.0, spp: int = 64) -> dict:
    """Orientation: a probe tilted toward +x is brighter under the cap nearest φ = 0 than
    under the cap nearest φ = 180° on the same ring. Returns both radiances."""
    from .render import Renderer
    from .scene import DeviceScene
    ring = np.isclose(basis.theta, basis.theta[np.argmax(basis.theta)])  # outermost ring
    idx = np.flatnonzero(ring)
    dphi = lambda target: np.abs((basis.phi[idx] - target + math.pi) % (2 * math.pi) - math.pi)
    j0, j180 = int(idx[np.argmin(dphi(0.0))]), int(idx[np.argmin(dphi(math.pi))])
    scene = DeviceScene(probe_shapes(2.0, tilt_deg=tilt_deg), basis, geometry=geometry,
                        optics=optics, resolution=8, field_mm=2.0)
    r = (Renderer(scene, spp=spp, seed=0, method="camera_side") if method == "camera"
         else Renderer(scene, spp=spp, seed=0))
    w = np.zeros(basis.m)
    out = {}
    for name, j in (("phi0", j0), ("phi180", j180)):
        w[:] = 0
        w[j] = 1
        out[name] = float(r.render_one(Pattern(f"cap_{j}", w.copy())).mean())
        out[name + "_cap"] = {"theta_deg": float(np.degrees(basis.theta[j])),
                              "phi_deg": float(np.degrees(basis.phi[j]))}
    return out
