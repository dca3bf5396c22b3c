"""The device checked by tracing and rendering its scene — each check a function that
computes and returns its results (``catadioptric validate-geometry`` composes them; the
charts are in :mod:`.device_figures`):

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

import numpy as np

from catadioptric.simulator import validation as val
from catadioptric.simulator.calibration import Calibration
from catadioptric.simulator.device import DeviceOptics, trace_phi
from catadioptric.simulator.geometry import DeviceGeometry
from catadioptric.simulator.patterns import BasisPatterns

#: The field must stay within this fraction of its centre value over the object.
HOMOGENEITY_TOLERANCE = 0.05
#: Bound on |calibrated device / distant − 1| per basis direction.
CALIBRATION_TOLERANCE = 0.05
PHI_TOLERANCE_DEG = 0.05
ALPHAS = (0.05, 0.1, 0.2, 0.3, 0.35, 0.4, 0.45, 0.5)
FOCAL_LENGTHS = (35.0, 50.0, 75.0)


def phi_check(g: DeviceGeometry, optics: DeviceOptics, *, rays: int) -> dict:
    main = val.trace_projector_rays(g, optics, n_rays=rays)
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
    by_alpha = {f"{a:g}": val.field_profile(g, dataclasses.replace(optics, mirror_alpha=a),
                                            **kw) for a in alphas}
    by_f = {}
    for f in ((g.focal_length_mm,) if quick else FOCAL_LENGTHS):
        gf = DeviceGeometry(focal_length_mm=f, hole_radius_mm=g.hole_radius_mm)
        by_f[f"{f:g}"] = val.field_profile(gf, val.scaled_optics(optics, gf), **kw)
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
        one = val.calibration_check(g, oa, basis, mirror_scatters=1, **kw)
        many = val.calibration_check(g, oa, basis, **kw)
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
    return {f"{f:g}": val.parallax(DeviceGeometry(focal_length_mm=f,
                                                  hole_radius_mm=g.hole_radius_mm))
            for f in FOCAL_LENGTHS}


def calibration_checks(g, optics, basis, *, quick: bool) -> dict:
    cal = Calibration.derive(g, optics)
    seeds = (1, 2) if quick else (1, 2, 3, 4)
    spp = 16 if quick else 64
    cam = val.calibration_check(g, optics, basis, method="camera", spp=spp, seeds=seeds)
    cam1 = val.calibration_check(g, optics, basis, method="camera", mirror_scatters=1,
                                 spp=spp, seeds=seeds)
    pt_caps = [0, 8] if quick else [j for j in (0, 4, 8, 15, 22, 31, 40, 50) if j < basis.m]
    pt = val.calibration_check(g, optics, basis, method="ptracer", probe_radius_mm=6.0,
                               resolution=16, spp=1024 if quick else 16384, caps=pt_caps)
    pt_cam = val.calibration_check(g, optics, basis, method="camera", probe_radius_mm=6.0,
                                   resolution=16, spp=64, caps=pt_caps)
    cal.measured = {"camera_side_at_F": cam, "camera_side_at_F_single_scatter": cam1,
                    "ptracer_probe_6mm": pt, "camera_side_probe_6mm": pt_cam}
    return {"calibration": cal, "camera": cam, "single": cam1, "ptracer": pt,
            "ptracer_caps": pt_caps,
            "ptracer_vs_camera": (np.array(pt["ratio"]) / np.array(pt_cam["ratio"]) - 1)}


def lens_check(g, optics, basis, ideal_ptracer: dict, ideal_caps, *, quick: bool) -> dict:
    from catadioptric.simulator.fresnel_lens import trace_lens
    lens = trace_lens(n_rays=5000 if quick else 40000, aperture_mm=g.rim_radius_mm,
                      focal_length_mm=optics.lens_focal_length_mm,
                      radius_mm=optics.lens_radius_mm, pitch_mm=optics.lens_pitch_mm,
                      z_mm=optics.lens_z_mm)
    ls = dict(lens["summary"])
    tv = ls.pop("transmittance_vs_radius")
    faceted = dataclasses.replace(optics, lens="faceted")
    caps = [0, 22] if quick else [j for j in (0, 8, 22, 40) if j < basis.m]
    fac = val.calibration_check(g, faceted, basis, method="ptracer", probe_radius_mm=6.0,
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
