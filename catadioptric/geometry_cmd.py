"""``catadioptric validate-geometry``: the device checked by tracing and rendering its scene.

Writes ``DIR/geometry.json`` and PNG charts:

- ``phi_error.png`` — Φ against rays traced from projector pixels through the ideal lens and
  the mirror mesh (direction at F against Φ⁻¹), and the mirror's tessellation convergence;
- ``field.png`` — the focus spot / field homogeneity (irradiance on a white disk at F under
  the calibrated uniform pattern against r) for a range of mirror roughness α and focal
  length f, with the light efficiency, and the crosstalk at F from light scattered more than
  once (mirror → mirror, object → mirror → object) against α; the default α is the largest
  whose crosstalk keeps every calibrated basis direction within the tolerance (roughness buys
  homogeneity);
- ``angular_error.png`` — parallax (direction error against the requested ω) against the
  field position, for each f; the ideal lens adds no blur, the faceted lens's beam error
  adds ≈ its exit-angle error times the path to the mirror, converted to angle at F;
- ``calibration.png`` — the derived transfer K(θ), the calibration factor c(θ), and
  ``calibrated_device_vs_distant`` per basis direction with the full light transport:
  a Lambertian probe at F under each of the 60 calibrated caps, camera side with the full
  transport (``mirror_bounces`` scattering events; the light tracer through projector, lens
  and mirror agrees on a 6 mm probe) and with a single mirror scatter;
- the faceted Fresnel lens against the ideal one (exit-angle error, loss, transmittance, and
  the device rendered through it).
"""
from __future__ import annotations

import dataclasses
import os
import sys
import time

import numpy as np

#: The field must stay within this fraction of its centre value over the object.
HOMOGENEITY_TOLERANCE = 0.05
#: Bound on |calibrated device / distant − 1| per basis direction.
CALIBRATION_TOLERANCE = 0.05
ALPHAS = (0.05, 0.1, 0.2, 0.3, 0.35, 0.4, 0.45, 0.5)
FOCAL_LENGTHS = (35.0, 50.0, 75.0)


def _save(fig, path):
    from simulator.io import atomic_path
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=100, bbox_inches="tight", format="png")


def cmd_validate_geometry(args) -> int:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from simulator import validation as val
    from simulator.calibration import Calibration
    from simulator.device import DeviceOptics, paraboloid_mesh, trace_phi
    from simulator.fresnel_lens import trace_lens
    from simulator.geometry import DeviceGeometry
    from simulator.io import atomic_path, write_json
    from simulator.patterns import BasisPatterns

    t_start = time.perf_counter()
    quick = bool(getattr(args, "quick", False))
    g = DeviceGeometry(focal_length_mm=args.focal_length, hole_radius_mm=args.hole_radius)
    optics = DeviceOptics(mirror_rings=args.rings, mirror_segments=args.segments,
                          **({} if args.alpha is None else {"mirror_alpha": args.alpha}))
    optics.check(g)
    basis = BasisPatterns.regular(g)
    os.makedirs(args.out, exist_ok=True)
    log = (lambda msg: None) if args.quiet else (lambda msg: print(msg, file=sys.stderr,
                                                                   flush=True))
    timings = {}

    # 1. Φ through projector → ideal lens → mirror mesh, and the tessellation convergence
    t0 = time.perf_counter()
    main = val.trace_projector_rays(g, optics, n_rays=args.rays)
    conv = []
    for rings, seg in ((40, 64), (80, 128), (160, 256), (320, 512)):
        r = trace_phi(g, n_rays=min(args.rays, 5000), rings=rings, segments=seg)
        conv.append({"rings": rings, "segments": seg,
                     "phi_max_error_deg": float(r["error_deg"].max())})
    timings["phi"] = time.perf_counter() - t0
    log(f"Φ: max error {main['error_deg'].max():.4f}° over {main['theta'].size} rays")

    # 2. field homogeneity against α (at f) and against f (at the default α)
    t0 = time.perf_counter()
    fp_kw = dict(spp=16, samples=2, resolution=48) if quick else {}
    alphas = (0.1, optics.mirror_alpha) if quick else ALPHAS
    by_alpha = {f"{a:g}": val.field_profile(g, dataclasses.replace(optics, mirror_alpha=a),
                                            **fp_kw) for a in alphas}
    by_f = {}
    for f in ((g.focal_length_mm,) if quick else FOCAL_LENGTHS):
        gf = DeviceGeometry(focal_length_mm=f, hole_radius_mm=g.hole_radius_mm)
        by_f[f"{f:g}"] = val.field_profile(gf, val.scaled_optics(optics, gf), **fp_kw)
    homogeneous = [float(a) for a, p in by_alpha.items()
                   if min(p["min_relative_within_object"], p["relative_at_object_edge"])
                   >= 1 - HOMOGENEITY_TOLERANCE]
    timings["field"] = time.perf_counter() - t0
    log("field: E(10 mm)/E(0) " + ", ".join(f"α={a}: {p['relative_at_object_edge']:.3f}"
                                             for a, p in by_alpha.items()))

    # 2b. crosstalk: light the mirror scatters more than once, against α (camera side at F:
    # full transport over single scatter, one cap per ring)
    t0 = time.perf_counter()
    xt_caps = [0, 8, 22, 50]
    xt_alphas = (optics.mirror_alpha,) if quick else (0.1, 0.2, 0.3, 0.45)
    by_alpha_xt = {}
    for a in xt_alphas:
        oa = dataclasses.replace(optics, mirror_alpha=a)
        kw = dict(method="camera", caps=xt_caps, spp=16 if quick else 64)
        one = val.calibration_check(g, oa, basis, mirror_scatters=1, **kw)
        many = val.calibration_check(g, oa, basis, **kw)
        r1, rn = np.array(one["ratio"]), np.array(many["ratio"])
        by_alpha_xt[f"{a:g}"] = {
            "caps": xt_caps, "theta_deg": many["theta_deg"],
            "extra": (rn / r1 - 1).round(6).tolist(),
            "se": (rn / r1 * np.hypot(np.array(one["se"]) / r1,
                                      np.array(many["se"]) / rn)).round(6).tolist(),
            "calibrated_vs_distant": many["relative_difference"]}
    low_crosstalk = [float(a) for a, x in by_alpha_xt.items()
                     if max(abs(e) + 2 * s for e, s in zip(x["calibrated_vs_distant"], x["se"]))
                     <= CALIBRATION_TOLERANCE]
    timings["crosstalk"] = time.perf_counter() - t0
    log("crosstalk (outer-ring cap): " + ", ".join(f"α={a}: {x['extra'][-1]:+.3f}"
                                                   for a, x in by_alpha_xt.items()))

    # 3. angular error: parallax against field position for each f; lens blur
    par = {f"{f:g}": val.parallax(DeviceGeometry(focal_length_mm=f,
                                                 hole_radius_mm=g.hole_radius_mm))
           for f in FOCAL_LENGTHS}

    # 4. calibration: derived, then measured against the distant rung
    t0 = time.perf_counter()
    cal = Calibration.derive(g, optics)
    # full transport (optics.mirror_bounces scatters) and single scatter, 60 caps, at F
    seeds = (1, 2) if quick else (1, 2, 3, 4)
    cam = val.calibration_check(g, optics, basis, method="camera",
                                spp=16 if quick else 64, seeds=seeds)
    cam1 = val.calibration_check(g, optics, basis, method="camera", mirror_scatters=1,
                                 spp=16 if quick else 64, seeds=seeds)
    # the light tracer against the camera side, same transport, on a 6 mm probe
    pt_caps = [0, 8] if quick else [0, 4, 8, 15, 22, 31, 40, 50]
    pt = val.calibration_check(g, optics, basis, method="ptracer", probe_radius_mm=6.0,
                               resolution=16, spp=1024 if quick else 16384, caps=pt_caps)
    pt_cam = val.calibration_check(g, optics, basis, method="camera", probe_radius_mm=6.0,
                                   resolution=16, spp=64, caps=pt_caps)
    pt_vs_cam = (np.array(pt["ratio"]) / np.array(pt_cam["ratio"]) - 1)
    cal.measured = {"camera_side_at_F": cam, "camera_side_at_F_single_scatter": cam1,
                    "ptracer_probe_6mm": pt, "camera_side_probe_6mm": pt_cam}
    log(f"calibration: max |device/distant − 1| = {cam['max_abs_relative_difference']:.4f} "
        f"(single scatter {cam1['max_abs_relative_difference']:.4f}); light tracer vs camera "
        f"side (6 mm probe): {np.abs(pt_vs_cam).max():.4f} (SE {pt['se_pooled']:.4f})")
    timings["calibration"] = time.perf_counter() - t0

    # 5. the faceted Fresnel lens against the ideal one
    t0 = time.perf_counter()
    lens = trace_lens(n_rays=5000 if quick else 40000, aperture_mm=g.rim_radius_mm,
                      focal_length_mm=optics.lens_focal_length_mm,
                      radius_mm=optics.lens_radius_mm, pitch_mm=optics.lens_pitch_mm,
                      z_mm=optics.lens_z_mm)
    ls = dict(lens["summary"])
    tv = ls.pop("transmittance_vs_radius")
    faceted = dataclasses.replace(optics, lens="faceted")
    fac_caps = [0, 22] if quick else [0, 8, 22, 40]
    fac = val.calibration_check(g, faceted, basis, method="ptracer", probe_radius_mm=6.0,
                                resolution=16, spp=1024 if quick else 16384, caps=fac_caps)
    ideal_same = [pt["ratio"][pt_caps.index(j)] for j in fac_caps if j in pt_caps]
    # blur at F from the beam's angle error ε: the ray meets the mirror displaced by
    # ε·(z_R − z_lens), i.e. by dθ = ε·(z_R − z_L)·cos²(θ/2)/f at F (dθ/dρ = cos²(θ/2)/f)
    th = np.radians(np.linspace(g.theta_min_deg, 89.0, 50))
    rho = 2 * g.focal_length_mm * np.tan(th / 2)
    path = g.mirror_z(rho) - optics.lens_z_mm
    blur = ls["median_error_deg"] * path * np.cos(th / 2) ** 2 / g.focal_length_mm
    blur_p90 = ls["p90_error_deg"] * path * np.cos(th / 2) ** 2 / g.focal_length_mm
    timings["lens"] = time.perf_counter() - t0

    out = {
        "device": g.to_dict(), "optics": optics.to_dict(),
        "phi_max_error_deg": float(main["error_deg"].max()),
        "phi_rms_error_deg": float(np.sqrt(np.mean(main["error_deg"] ** 2))),
        "phi_traced": "projector pixels → ideal lens (Mitsuba BSDF) → mirror mesh → F",
        "lens_axial_error_max_deg": float(main["axial_error_deg"].max()),
        "theta_range_traced_deg": [float(np.degrees(main["theta"].min())),
                                   float(np.degrees(main["theta"].max()))],
        "theta_min_deg": g.theta_min_deg, "theta_max_deg": g.theta_max_deg,
        "ideal_focus_miss_mm": {"max": float(main["miss_mm"].max()),
                                "rms": float(np.sqrt(np.mean(main["miss_mm"] ** 2)))},
        "tessellation_convergence": conv, "rays": int(main["theta"].size),
        "focus_spot": {a: {"fwhm_mm": p["spot_fwhm_mm"], "efficiency": p["efficiency"]}
                       for a, p in by_alpha.items()},
        "field_homogeneity": {
            "tolerance": HOMOGENEITY_TOLERANCE, "object_radius_mm": 10.0,
            "by_alpha": by_alpha, "by_focal_length_mm": by_f,
            "alphas_within_tolerance": homogeneous,
            "default_alpha": optics.mirror_alpha,
            "method": "white Lambertian disk at F (radius = hole radius: no beam shadow), "
                      "calibrated uniform pattern, camera-side device renderer"},
        "angular_error": {
            "parallax_by_focal_length_mm": par,
            "blur_ideal_lens_deg": 0.0,
            "blur_faceted_lens_deg": {"theta_deg": np.degrees(th).round(2).tolist(),
                                      "median": blur.round(4).tolist(),
                                      "p90": blur_p90.round(4).tolist()},
            "note": "each projector point lights x from one mirror point: roughness weights "
                    "directions (the field chart) but does not blur them"},
        "crosstalk": {
            "by_alpha": by_alpha_xt, "tolerance": CALIBRATION_TOLERANCE,
            "alphas_within_tolerance": low_crosstalk,
            "recommended_alpha": max(low_crosstalk) if low_crosstalk else None,
            "rule": "the largest α whose crosstalk (+2 SE) keeps the caps on every ring "
                    "within the calibration tolerance: roughness buys homogeneity, "
                    "interreflection limits it"},
        "calibration": cal.to_dict(),
        "calibrated_device_vs_distant": cam["relative_difference"],
        "calibrated_device_vs_distant_max": cam["max_abs_relative_difference"],
        "calibrated_device_vs_distant_se": cam["se"],
        "calibrated_device_vs_distant_method": (
            "Lambertian probe (0.5 mm) at F, camera-side renderer with "
            f"{optics.mirror_bounces} scattering events (agrees with the light tracer: "
            "ptracer_vs_camera_side_probe_6mm), 4 seeds, against ρ/π·∫cos θ dω"),
        "calibrated_device_vs_distant_single_scatter": cam1["relative_difference"],
        "calibrated_device_vs_distant_single_scatter_max": cam1["max_abs_relative_difference"],
        "ptracer_vs_camera_side_probe_6mm": pt_vs_cam.round(5).tolist(),
        "faceted_lens": {
            "summary": ls,
            "transmittance_vs_radius": {"edges_mm": np.asarray(tv["edges_mm"]).tolist(),
                                        "mean": np.asarray(tv["mean"]).round(5).tolist()},
            "device_vs_distant_probe_6mm": {"caps": fac_caps, "faceted": fac["ratio"],
                                            "ideal": ideal_same, "se": fac["se_pooled"]}},
        "tolerances": {"phi_deg": 0.05, "calibrated_device_vs_distant": CALIBRATION_TOLERANCE},
        "quick": quick,
        "timings_s": {k: round(v, 2) for k, v in timings.items()},
    }
    out["passed"] = bool(out["phi_max_error_deg"] <= 0.05 and
                         out["calibrated_device_vs_distant_max"] <= CALIBRATION_TOLERANCE)

    mesh = paraboloid_mesh(g, rings=args.rings, segments=args.segments)
    with atomic_path(os.path.join(args.out, "mirror.ply"), suffix=".ply") as tmp:
        mesh.export(tmp, file_type="ply")

    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    axes[0].plot(np.degrees(main["theta"]), main["error_deg"], ".", ms=1)
    axes[0].set(xlabel="θ [deg]", ylabel="|traced − Φ⁻¹| [deg]",
                title=f"Φ: projector → lens → mirror ({args.rings}×{args.segments})")
    axes[1].loglog([c["rings"] for c in conv], [c["phi_max_error_deg"] for c in conv], "o-")
    axes[1].axhline(0.05, color="r", ls="--", label="0.05° bound")
    axes[1].set(xlabel="rings (segments = 1.6 × rings)", ylabel="max error [deg]",
                title="tessellation convergence")
    axes[1].legend()
    _save(fig, os.path.join(args.out, "phi_error.png"))
    plt.close(fig)

    fig, axes = plt.subplots(1, 3, figsize=(16, 4.2))
    for a, p in by_alpha.items():
        axes[0].plot(p["r_mm"], p["relative"], label=f"α = {a} ({100 * p['efficiency']:.1f} %)")
    xa = [float(a) for a in by_alpha_xt]
    for f, p in by_f.items():
        axes[1].plot(p["r_mm"], p["relative"], label=f"f = {f} mm ({100 * p['efficiency']:.1f} %)")
    for ax, t in ((axes[0], f"f = {g.focal_length_mm:g} mm"),
                  (axes[1], f"α = {optics.mirror_alpha:g}")):
        ax.axhline(1 - HOMOGENEITY_TOLERANCE, color="k", ls=":", lw=1)
        ax.axvline(10.0, color="k", ls="--", lw=1)
        ax.set(xlabel="distance from F [mm]", ylabel="E(r) / E(0)", ylim=(0, 1.1),
               title=f"field homogeneity, {t} (light on object)")
        ax.legend(fontsize=7)
    aa = [float(a) for a in by_alpha]
    axes[2].plot(aa, [p["relative_at_object_edge"] for p in by_alpha.values()], "o-",
                 label="E(10 mm)/E(0)")
    axes[2].plot(aa, [10 * p["efficiency"] for p in by_alpha.values()], "s-",
                 label="10 × fraction of power on object")
    for k, th_k in enumerate(by_alpha_xt[next(iter(by_alpha_xt))]["theta_deg"]):
        axes[2].errorbar(xa, [1 + x["extra"][k] for x in by_alpha_xt.values()],
                         yerr=[x["se"][k] for x in by_alpha_xt.values()], fmt="^--", ms=4,
                         label=f"1 + crosstalk at F, cap at θ = {th_k:.0f}°")
    axes[2].axvline(optics.mirror_alpha, color="r", ls="--", label="default α")
    axes[2].set(xlabel="GGX α", title="homogeneity vs light")
    axes[2].legend(fontsize=8)
    _save(fig, os.path.join(args.out, "field.png"))
    plt.close(fig)

    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for f, p in par.items():
        axes[0].plot(p["r_mm"], p["max_deg"], "o-", label=f"f = {f} mm, max")
        axes[0].plot(p["r_mm"], p["rms_deg"], "x--", label=f"f = {f} mm, RMS")
    axes[0].axhline(np.degrees(basis.delta) / 2, color="k", ls=":", label="cap radius δ/2")
    axes[0].set(xlabel="distance from F [mm]", ylabel="direction error [deg]",
                title="parallax over the band")
    axes[0].legend(fontsize=7)
    axes[1].plot(np.degrees(th), blur, label="median")
    axes[1].plot(np.degrees(th), blur_p90, label="90th percentile")
    axes[1].set(xlabel="θ [deg]", ylabel="blur at F [deg]",
                title=f"faceted lens (pitch {optics.lens_pitch_mm:g} mm): beam error → blur")
    axes[1].legend()
    _save(fig, os.path.join(args.out, "angular_error.png"))
    plt.close(fig)

    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    axes[0].plot(np.degrees(cal.theta), cal.transfer / cal.transfer.min(), label="K(θ)/K(θ_min)")
    axes[0].plot(np.degrees(cal.theta), cal.factor, label="calibration c(θ)")
    axes[0].set(xlabel="θ [deg]", title=f"derived transfer (α = {optics.mirror_alpha:g}, Al)")
    axes[0].legend()
    axes[1].errorbar(cam1["theta_deg"], cam1["relative_difference"], yerr=cam1["se"],
                     fmt="o", ms=3, label="single mirror scatter (what c(θ) corrects)")
    axes[1].errorbar(np.array(cam["theta_deg"]) + 0.8, cam["relative_difference"],
                     yerr=cam["se"], fmt="D", ms=3,
                     label=f"{optics.mirror_bounces} scatters (interreflection)")
    axes[1].axhline(CALIBRATION_TOLERANCE, color="r", ls=":", lw=1)
    axes[1].errorbar(pt["theta_deg"], pt_vs_cam, yerr=pt["se_pooled"], fmt="s", ms=4,
                     label="light tracer / camera side, 6 mm probe")
    axes[1].axhline(0, color="k", lw=1)
    axes[1].set(xlabel="θ of the cap [deg]", ylabel="relative difference",
                title="calibrated device vs distant, per basis direction")
    axes[1].legend(fontsize=8)
    _save(fig, os.path.join(args.out, "calibration.png"))
    plt.close(fig)

    write_json(os.path.join(args.out, "calibration.json"),
               {"device": g.to_dict(), "optics": optics.to_dict(), **cal.to_dict()})
    write_json(os.path.join(args.out, "geometry.json"), out)
    log(f"phi_max_error_deg = {out['phi_max_error_deg']:.5f}; calibrated_device_vs_distant "
        f"max {out['calibrated_device_vs_distant_max']:.4f}; wrote {args.out}/geometry.json "
        f"({time.perf_counter() - t_start:.0f} s)")
    return 0 if out["passed"] else 1
