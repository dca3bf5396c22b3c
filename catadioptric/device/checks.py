"""The device checked by tracing and rendering its scene, all in this one module: first the
measurements (a Lambertian probe at F, rays traced from the projector, the rendered field
profile, the parallax, calibration ratios against the distant rung, which side a tilted
probe is lit from), which the sweeps' objectives also use; then the checks, each a
function that computes and returns its results (``catadioptric validate-geometry``
composes them; the charts are in :mod:`catadioptric.device.figures`). The tracers they build on are
optics and stay in the simulator: Φ traced through the mirror mesh
(:func:`catadioptric.simulator.optics.device.trace_phi`) and rays through the faceted lens
(:func:`catadioptric.simulator.optics.fresnel_lens.trace_lens`, which the calibration uses too).
Lengths [mm], angles [deg] in the returned dictionaries, radiance [W/(sr·m²)] relative
(calibrated unit radiance at F = 1). The checks:

- :func:`phi_check` — Φ against rays traced from projector pixels through the ideal lens and
  the mirror mesh (direction at F against Φ⁻¹), and the tessellation convergence;
- :func:`field_check` — the focus spot / field homogeneity (irradiance on a white disk at F
  under the calibrated uniform pattern against r) for a range of mirror roughness α and
  focal length f, with the light on the object;
- :func:`crosstalk_check` — light at F scattered more than once (mirror → mirror, object →
  mirror → object) against α; the default α is the largest whose crosstalk keeps every
  calibrated basis direction within the tolerance (roughness buys homogeneity);
- :func:`parallax_check` — the direction error against the field position for each f;
- :func:`calibration_checks` — the derived transfer K(θ) and calibration c(θ), and
  ``calibrated_device_vs_distant`` per basis direction with the full light transport and
  with a single mirror scatter, and the light tracer against the camera side;
- :func:`lens_check` — the faceted Fresnel lens against the ideal one.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from catadioptric.simulator.optics import lens as lens_plugin
from catadioptric.simulator.optics.calibration import Calibration, lambertian_cap_radiance
from catadioptric.simulator.optics.device import DeviceOptics, mirror_shape, scaled_optics, trace_phi
from catadioptric.simulator.errors import InputError
from catadioptric.simulator.optics.geometry import (DeviceGeometry, angle_between, angle_to_axis,
                                             direction, projection_jacobian)
from catadioptric.simulator.optics.patterns import (BasisPatterns, Pattern, basis_series,
                                             uniform_pattern)
from catadioptric.simulator.rendering.render import Renderer
from catadioptric.simulator.runtime import mi
from catadioptric.simulator.rendering.scene import DeviceScene

#: The field must stay within this fraction of its centre value over the object.
HOMOGENEITY_TOLERANCE = 0.05
#: Bound on |calibrated device / distant − 1| per basis direction.
CALIBRATION_TOLERANCE = 0.05
PHI_TOLERANCE_DEG = 0.05
ALPHAS = (0.05, 0.1, 0.2, 0.3, 0.35, 0.4, 0.45, 0.5)
FOCAL_LENGTHS = (35.0, 50.0, 75.0)


# --- the measurements: probes, traced rays, rendered fields and calibration ratios (each renders
# or traces the device's Mitsuba scene or its parts; none uses a closed form for what it checks) ---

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

    Rendered from the camera side (:class:`catadioptric.simulator.rendering.render.Renderer`, ``method="camera_side"``).
    The disk's radius is ``radius_mm`` ≤ the hole radius, so it casts no shadow on the beam.
    Returns ``r_mm`` (bin centres, 0.5 mm bins), ``relative`` E(r)/E(0), ``spot_fwhm_mm``
    (diameter where E falls to half, or None if it does not within ``radius_mm``),
    ``relative_at_object_edge`` (at ``object_radius_mm``; E(0) from a quadratic fit within
    3 mm), and ``efficiency`` — the fraction
    of the projector's power that lands within ``object_radius_mm`` of F.
    """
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
    projection Jacobian, :func:`catadioptric.simulator.optics.geometry.projection_jacobian`), T_p the raster's
    coverage of pixel p and θ_p = Φ⁻¹ of its centre. With the calibration, pixel p sends
    radiance T_p to F; this removes the raster's discretisation (pixel coverage by s×s
    supersampling) from a comparison with the distant rung's closed form."""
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
    per pixel). Both follow ``optics.mirror_bounces`` scattering events over every surface
    (``mirror_scatters`` overrides the count for the camera side: 1 = single mirror scatter,
    what the calibration corrects; more adds the mirror's interreflection, which it cannot). The seeds (≥ 2) give the noise: ``se`` is the standard error of the mean
    ratio per cap (n − 1 degrees of freedom), ``se_pooled`` its RMS over the caps (outer
    caps are noisier than inner ones). The probe radius is small so that the field fall-off
    (second order in r; parallax cancels to first order on a disk centred at F) stays below
    the noise; its size is reported.
    """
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
                         mirror_scatters=mirror_scatters, method="camera_side",
                         object_interreflection=True)  # the light tracer's transport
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


# --- the checks validate-geometry composes ---

def phi_check(g: DeviceGeometry, optics: DeviceOptics, *, rays: int) -> dict:
    main = trace_projector_rays(g, optics, n_rays=rays)
    conv = []
    for rings, seg in ((40, 64), (80, 128), (160, 256), (320, 512)):
        r = trace_phi(g, n_rays=min(rays, 5000), rings=rings, segments=seg)
        conv.append({"rings": rings, "segments": seg,
                     "phi_max_error_deg": float(r["error_deg"].max())})
    return {
        "traced": main, "convergence": conv,
        "phi_max_error_deg": float(main["error_deg"].max()),
        "phi_rms_error_deg": float(np.sqrt(np.mean(main["error_deg"] ** 2))),
        "lens_axial_error_max_deg": float(main["axial_error_deg"].max()),
        "theta_range_traced_deg": [float(np.degrees(main["theta"].min())),
                                   float(np.degrees(main["theta"].max()))],
        "ideal_focus_miss_mm": {"max": float(main["miss_mm"].max()),
                                "rms": float(np.sqrt(np.mean(main["miss_mm"] ** 2)))},
        "rays": int(main["theta"].size)}


def field_check(g: DeviceGeometry, optics: DeviceOptics, *, quick: bool) -> dict:
    kw = dict(spp=16, samples=2, resolution=48) if quick else {}
    alphas = (0.1, optics.mirror_alpha) if quick else ALPHAS
    by_alpha = {f"{a:g}": field_profile(g, dataclasses.replace(optics, mirror_alpha=a), **kw)
                for a in alphas}
    by_f = {}
    for f in ((g.focal_length_mm,) if quick else FOCAL_LENGTHS):
        gf = DeviceGeometry(focal_length_mm=f, hole_radius_mm=g.hole_radius_mm)
        by_f[f"{f:g}"] = field_profile(gf, scaled_optics(optics, gf), **kw)
    homogeneous = [float(a) for a, p in by_alpha.items()
                   if min(p["min_relative_within_object"], p["relative_at_object_edge"])
                   >= 1 - HOMOGENEITY_TOLERANCE]
    return {"tolerance": HOMOGENEITY_TOLERANCE, "object_radius_mm": 10.0,
            "by_alpha": by_alpha, "by_focal_length_mm": by_f,
            "alphas_within_tolerance": homogeneous, "default_alpha": optics.mirror_alpha,
            "method": "white Lambertian disk at F (radius = hole radius: no beam shadow), "
                      "calibrated uniform pattern, camera-side device renderer"}


def crosstalk_check(g, optics, basis, *, quick: bool) -> dict:
    """Full transport over single scatter at F, one cap per ring, against α."""
    caps = [0, 8, 22, 50] if basis.m > 50 else sorted({0, basis.m // 3, basis.m - 1})
    alphas = (optics.mirror_alpha,) if quick else (0.1, 0.2, 0.3, 0.45)
    by_alpha = {}
    for a in alphas:
        oa = dataclasses.replace(optics, mirror_alpha=a)
        kw = dict(method="camera", caps=caps, spp=16 if quick else 64)
        one = calibration_check(g, oa, basis, mirror_scatters=1, **kw)
        many = calibration_check(g, oa, basis, **kw)
        r1, rn = np.array(one["ratio"]), np.array(many["ratio"])
        by_alpha[f"{a:g}"] = {
            "caps": caps, "theta_deg": many["theta_deg"],
            "extra": (rn / r1 - 1).round(6).tolist(),
            "se": (rn / r1 * np.hypot(np.array(one["se"]) / r1,
                                      np.array(many["se"]) / rn)).round(6).tolist(),
            "calibrated_vs_distant": many["relative_difference"]}
    low = [float(a) for a, x in by_alpha.items()
           if max(abs(e) + 2 * s for e, s in zip(x["calibrated_vs_distant"], x["se"]))
           <= CALIBRATION_TOLERANCE]
    return {"by_alpha": by_alpha, "tolerance": CALIBRATION_TOLERANCE,
            "alphas_within_tolerance": low, "recommended_alpha": max(low) if low else None,
            "rule": "the largest α whose crosstalk (+2 SE) keeps the caps on every ring "
                    "within the calibration tolerance: roughness buys homogeneity, "
                    "interreflection limits it"}


def parallax_check(g: DeviceGeometry) -> dict:
    return {f"{f:g}": parallax(DeviceGeometry(focal_length_mm=f,
                                                  hole_radius_mm=g.hole_radius_mm))
            for f in FOCAL_LENGTHS}


def calibration_checks(g, optics, basis, *, quick: bool) -> dict:
    cal = Calibration.derive(g, optics)
    seeds = (1, 2) if quick else (1, 2, 3, 4)
    spp = 16 if quick else 64
    cam = calibration_check(g, optics, basis, method="camera", spp=spp, seeds=seeds)
    cam1 = calibration_check(g, optics, basis, method="camera", mirror_scatters=1,
                                 spp=spp, seeds=seeds)
    pt_caps = [0, 8] if quick else [j for j in (0, 4, 8, 15, 22, 31, 40, 50) if j < basis.m]
    pt = calibration_check(g, optics, basis, method="ptracer", probe_radius_mm=6.0,
                               resolution=16, spp=1024 if quick else 16384, caps=pt_caps)
    pt_cam = calibration_check(g, optics, basis, method="camera", probe_radius_mm=6.0,
                                   resolution=16, spp=64, caps=pt_caps)
    cal.measured = {"camera_side_at_F": cam, "camera_side_at_F_single_scatter": cam1,
                    "ptracer_probe_6mm": pt, "camera_side_probe_6mm": pt_cam}
    return {"calibration": cal, "camera": cam, "single": cam1, "ptracer": pt,
            "ptracer_caps": pt_caps,
            "ptracer_vs_camera": (np.array(pt["ratio"]) / np.array(pt_cam["ratio"]) - 1)}


def lens_check(g, optics, basis, ideal_ptracer: dict, ideal_caps, *, quick: bool) -> dict:
    from catadioptric.simulator.optics.fresnel_lens import trace_lens
    lens = trace_lens(n_rays=5000 if quick else 40000, aperture_mm=g.rim_radius_mm,
                      focal_length_mm=optics.lens_focal_length_mm,
                      radius_mm=optics.lens_radius_mm, pitch_mm=optics.lens_pitch_mm,
                      z_mm=optics.lens_z_mm)
    ls = dict(lens["summary"])
    tv = ls.pop("transmittance_vs_radius")
    faceted = dataclasses.replace(optics, lens="faceted")
    caps = [0, 22] if quick else [j for j in (0, 8, 22, 40) if j < basis.m]
    fac = calibration_check(g, faceted, basis, method="ptracer", probe_radius_mm=6.0,
                                resolution=16, spp=1024 if quick else 16384, caps=caps)
    ideal = [ideal_ptracer["ratio"][ideal_caps.index(j)] for j in caps if j in ideal_caps]
    # blur at F from the beam's angle error ε: the ray meets the mirror displaced by
    # ε·(z_R − z_lens), i.e. by dθ = ε·(z_R − z_L)·cos²(θ/2)/f at F (dθ/dρ = cos²(θ/2)/f)
    th = np.radians(np.linspace(g.theta_min_deg, 89.0, 50))
    rho = 2 * g.focal_length_mm * np.tan(th / 2)
    path = g.mirror_z(rho) - optics.lens_z_mm
    scale = path * np.cos(th / 2) ** 2 / g.focal_length_mm
    return {"summary": ls, "transmittance_vs_radius": {
        "edges_mm": np.asarray(tv["edges_mm"]).tolist(),
        "mean": np.asarray(tv["mean"]).round(5).tolist()},
        "device_vs_distant_probe_6mm": {"caps": caps, "faceted": fac["ratio"], "ideal": ideal,
                                        "se": fac["se_pooled"]},
        "blur": {"theta_deg": np.degrees(th).round(2).tolist(),
                 "median": (ls["median_error_deg"] * scale).round(4).tolist(),
                 "p90": (ls["p90_error_deg"] * scale).round(4).tolist()}}


def validate_device(g: DeviceGeometry, optics: DeviceOptics, basis: BasisPatterns, *,
                    rays: int, quick: bool, log=lambda msg: None) -> dict:
    """All checks; returns the results (``geometry.json``) and the parts the charts need."""
    import time
    timings = {}

    def timed(name, fn, *a, **kw):
        t0 = time.perf_counter()
        out = fn(*a, **kw)
        timings[name] = round(time.perf_counter() - t0, 2)
        return out

    phi = timed("phi", phi_check, g, optics, rays=rays)
    log(f"Φ: max error {phi['phi_max_error_deg']:.4f}° over {phi['rays']} rays")
    field = timed("field", field_check, g, optics, quick=quick)
    log("field: E(10 mm)/E(0) " + ", ".join(f"α={a}: {p['relative_at_object_edge']:.3f}"
                                             for a, p in field["by_alpha"].items()))
    xt = timed("crosstalk", crosstalk_check, g, optics, basis, quick=quick)
    log("crosstalk (outer-ring cap): " + ", ".join(f"α={a}: {x['extra'][-1]:+.3f}"
                                                   for a, x in xt["by_alpha"].items()))
    par = parallax_check(g)
    cc = timed("calibration", calibration_checks, g, optics, basis, quick=quick)
    cam, cam1 = cc["camera"], cc["single"]
    log(f"calibration: max |device/distant − 1| = {cam['max_abs_relative_difference']:.4f} "
        f"(single scatter {cam1['max_abs_relative_difference']:.4f}); light tracer vs camera "
        f"side (6 mm probe): {np.abs(cc['ptracer_vs_camera']).max():.4f} "
        f"(SE {cc['ptracer']['se_pooled']:.4f})")
    lens = timed("lens", lens_check, g, optics, basis, cc["ptracer"], cc["ptracer_caps"],
                 quick=quick)
    out = {
        "device": g.to_dict(), "optics": optics.to_dict(),
        **{k: v for k, v in phi.items() if k not in ("traced", "convergence")},
        "phi_traced": "projector pixels → ideal lens (Mitsuba BSDF) → mirror mesh → F",
        "theta_min_deg": g.theta_min_deg, "theta_max_deg": g.theta_max_deg,
        "tessellation_convergence": phi["convergence"],
        "focus_spot": {a: {"fwhm_mm": p["spot_fwhm_mm"], "efficiency": p["efficiency"]}
                       for a, p in field["by_alpha"].items()},
        "field_homogeneity": field,
        "angular_error": {
            "parallax_by_focal_length_mm": par, "blur_ideal_lens_deg": 0.0,
            "blur_faceted_lens_deg": lens["blur"],
            "note": "each projector point lights x from one mirror point: roughness weights "
                    "directions (the field chart) but does not blur them"},
        "crosstalk": xt,
        "calibration": cc["calibration"].to_dict(),
        "calibrated_device_vs_distant": cam["relative_difference"],
        "calibrated_device_vs_distant_max": cam["max_abs_relative_difference"],
        "calibrated_device_vs_distant_se": cam["se"],
        "calibrated_device_vs_distant_method": (
            "Lambertian probe (0.5 mm) at F, camera-side renderer with "
            f"{optics.mirror_bounces} scattering events (agrees with the light tracer: "
            "ptracer_vs_camera_side_probe_6mm), against ρ/π·∫cos θ dω"),
        "calibrated_device_vs_distant_single_scatter": cam1["relative_difference"],
        "calibrated_device_vs_distant_single_scatter_max": cam1["max_abs_relative_difference"],
        "ptracer_vs_camera_side_probe_6mm": cc["ptracer_vs_camera"].round(5).tolist(),
        "faceted_lens": {k: v for k, v in lens.items() if k != "blur"},
        "tolerances": {"phi_deg": PHI_TOLERANCE_DEG,
                       "calibrated_device_vs_distant": CALIBRATION_TOLERANCE},
        "quick": quick, "timings_s": timings,
    }
    out["passed"] = bool(out["phi_max_error_deg"] <= PHI_TOLERANCE_DEG and
                         out["calibrated_device_vs_distant_max"] <= CALIBRATION_TOLERANCE)
    parts = {"phi": phi, "field": field, "crosstalk": xt, "parallax": par, "calib": cc,
             "lens": lens}
    return {"results": out, "parts": parts}
