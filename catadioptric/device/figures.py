"""Charts of ``catadioptric validate-geometry`` (from :mod:`catadioptric.device.checks` results)."""
from __future__ import annotations

import os

import numpy as np

from catadioptric.device.checks import CALIBRATION_TOLERANCE, HOMOGENEITY_TOLERANCE, PHI_TOLERANCE_DEG
from catadioptric.output.figures import save_figure, plt


def phi_chart(path, phi, *, rings, segments):
    main, conv = phi["traced"], phi["convergence"]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    axes[0].plot(np.degrees(main["theta"]), main["error_deg"], ".", ms=1)
    axes[0].set(xlabel="θ [deg]", ylabel="|traced − Φ⁻¹| [deg]",
                title=f"Φ: projector → lens → mirror ({rings}×{segments})")
    axes[1].loglog([c["rings"] for c in conv], [c["phi_max_error_deg"] for c in conv], "o-")
    axes[1].axhline(PHI_TOLERANCE_DEG, color="r", ls="--", label=f"{PHI_TOLERANCE_DEG}° bound")
    axes[1].set(xlabel="rings (segments = 1.6 × rings)", ylabel="max error [deg]",
                title="tessellation convergence")
    axes[1].legend()
    return save_figure(fig, path)


def field_chart(path, field, xt, *, focal_length_mm, alpha):
    by_alpha, by_f, by_xt = field["by_alpha"], field["by_focal_length_mm"], xt["by_alpha"]
    fig, axes = plt.subplots(1, 3, figsize=(16, 4.2))
    for a, p in by_alpha.items():
        axes[0].plot(p["r_mm"], p["relative"], label=f"α = {a} ({100 * p['efficiency']:.1f} %)")
    for f, p in by_f.items():
        axes[1].plot(p["r_mm"], p["relative"], label=f"f = {f} mm ({100 * p['efficiency']:.1f} %)")
    for ax, t in ((axes[0], f"f = {focal_length_mm:g} mm"), (axes[1], f"α = {alpha:g}")):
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
    xa = [float(a) for a in by_xt]
    first = next(iter(by_xt.values()))
    for k, th_k in enumerate(first["theta_deg"]):
        axes[2].errorbar(xa, [1 + x["extra"][k] for x in by_xt.values()],
                         yerr=[x["se"][k] for x in by_xt.values()], fmt="^--", ms=4,
                         label=f"1 + crosstalk at F, cap at θ = {th_k:.0f}°")
    axes[2].axvline(alpha, color="r", ls="--", label="default α")
    axes[2].set(xlabel="GGX α", title="homogeneity vs light")
    axes[2].legend(fontsize=8)
    return save_figure(fig, path)


def angular_chart(path, par, lens, *, delta_deg, pitch_mm):
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for f, p in par.items():
        axes[0].plot(p["r_mm"], p["max_deg"], "o-", label=f"f = {f} mm, max")
        axes[0].plot(p["r_mm"], p["rms_deg"], "x--", label=f"f = {f} mm, RMS")
    axes[0].axhline(delta_deg / 2, color="k", ls=":", label="cap radius δ/2")
    axes[0].set(xlabel="distance from F [mm]", ylabel="direction error [deg]",
                title="parallax over the band")
    axes[0].legend(fontsize=7)
    b = lens["blur"]
    axes[1].plot(b["theta_deg"], b["median"], label="median")
    axes[1].plot(b["theta_deg"], b["p90"], label="90th percentile")
    axes[1].set(xlabel="θ [deg]", ylabel="blur at F [deg]",
                title=f"faceted lens (pitch {pitch_mm:g} mm): beam error → blur")
    axes[1].legend()
    return save_figure(fig, path)


def calibration_chart(path, cc, *, alpha, bounces):
    cal, cam, cam1, pt = cc["calibration"], cc["camera"], cc["single"], cc["ptracer"]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    axes[0].plot(np.degrees(cal.theta), cal.transfer / cal.transfer.min(), label="K(θ)/K(θ_min)")
    axes[0].plot(np.degrees(cal.theta), cal.factor, label="calibration c(θ)")
    axes[0].set(xlabel="θ [deg]", title=f"derived transfer (α = {alpha:g}, Al)")
    axes[0].legend()
    axes[1].errorbar(cam1["theta_deg"], cam1["relative_difference"], yerr=cam1["se"],
                     fmt="o", ms=3, label="single mirror scatter (what c(θ) corrects)")
    axes[1].errorbar(np.array(cam["theta_deg"]) + 0.8, cam["relative_difference"],
                     yerr=cam["se"], fmt="D", ms=3, label=f"{bounces} scatters (interreflection)")
    axes[1].axhline(CALIBRATION_TOLERANCE, color="r", ls=":", lw=1)
    axes[1].errorbar(pt["theta_deg"], cc["ptracer_vs_camera"], yerr=pt["se_pooled"], fmt="s",
                     ms=4, label="light tracer / camera side, 6 mm probe")
    axes[1].axhline(0, color="k", lw=1)
    axes[1].set(xlabel="θ of the cap [deg]", ylabel="relative difference",
                title="calibrated device vs distant, per basis direction")
    axes[1].legend(fontsize=8)
    return save_figure(fig, path)


def write_charts(out, parts, *, geometry, optics, basis) -> list[str]:
    import math
    return [
        phi_chart(os.path.join(out, "phi_error.png"), parts["phi"], rings=optics.mirror_rings,
                  segments=optics.mirror_segments),
        field_chart(os.path.join(out, "field.png"), parts["field"], parts["crosstalk"],
                    focal_length_mm=geometry.focal_length_mm, alpha=optics.mirror_alpha),
        angular_chart(os.path.join(out, "angular_error.png"), parts["parallax"], parts["lens"],
                      delta_deg=math.degrees(basis.delta), pitch_mm=optics.lens_pitch_mm),
        calibration_chart(os.path.join(out, "calibration.png"), parts["calib"],
                          alpha=optics.mirror_alpha, bounces=optics.mirror_bounces)]


def device_drawing(path, geometry, optics, *, object_mm=20.0):
    """A cross-section of the device to scale in x–z: projector at the focal point of the
    Fresnel lens, the paraboloid mirror with its hole, the object at F, the camera above,
    and projector rays that leave the lens parallel and meet at F (eqs. 3–5)."""
    f, rim, hole = geometry.focal_length_mm, geometry.rim_radius_mm, geometry.hole_radius_mm
    zl, fl = optics.lens_z_mm, optics.lens_focal_length_mm
    zp = zl - fl
    fig, ax = plt.subplots(figsize=(7.5, 6.2))
    r = np.linspace(hole, rim, 200)
    for sgn in (1, -1):
        ax.plot(sgn * r, geometry.mirror_z(r), "k-", lw=2.5)
    ax.plot([-optics.lens_radius_mm, optics.lens_radius_mm], [zl, zl], "C0-", lw=3)
    ax.text(optics.lens_radius_mm, zl - 6, "Fresnel lens", color="C0", ha="right", fontsize=8)
    ax.plot([0], [zp], "C3^", ms=10)
    ax.text(5, zp, f"projector (at the lens's focal point, f_L = {fl:g} mm)", color="C3",
            fontsize=8, va="center")
    for theta in np.radians([20, 40, 60, 80]):
        rho = 2 * f * np.tan(theta / 2)
        for sgn in (1, -1):
            x = sgn * rho
            ax.plot([0, x], [zp, zl], "C3-", lw=0.6, alpha=0.7)
            ax.plot([x, x], [zl, geometry.mirror_z(rho)], "C1-", lw=0.8)
            ax.plot([x, 0], [geometry.mirror_z(rho), 0], "C2-", lw=0.8)
    ax.plot([-object_mm / 2, object_mm / 2], [0, 0], "C4-", lw=4)
    ax.text(object_mm / 2 + 3, -4, "object at F", color="C4", fontsize=8)
    cam = min(optics.camera_distance_mm, 2.2 * f)
    ax.plot([0], [cam], "ks", ms=9)
    ax.annotate("", xy=(0, f + 2), xytext=(0, cam - 3), arrowprops=dict(arrowstyle="->"))
    ax.text(4, cam, f"camera ({optics.camera_distance_mm:g} mm above F, drawn closer; it "
            "looks through the hole)",
            fontsize=8, va="center")
    ax.text(hole + 2, f + 2, f"hole r = {hole:g} mm → θ_min = {geometry.theta_min_deg:.1f}°",
            fontsize=8)
    ax.set(aspect="equal", xlabel="x [mm]", ylabel="z [mm] (optical axis; F at 0)",
           title=f"the device: paraboloid z = f − r²/4f, f = {f:g} mm, rim {rim:g} mm; "
                 "beam (orange) reflects through F (green)")
    ax.set_ylim(zp - 10, cam + 10)
    return save_figure(fig, path)
