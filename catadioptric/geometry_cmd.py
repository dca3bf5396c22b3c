"""``catadioptric validate-geometry``: the device geometry checked by ray tracing.

So far (first part of the device rung): Φ against rays traced from projector-plane points
through the Mitsuba mirror mesh, θ_min/θ_max, the ideal focus (how far the reflected rays pass
from F), the tessellation convergence, and the mirror exported as PLY. Field homogeneity,
parallax and the radiometric calibration need the rough mirror and light tracing (to come).
"""
from __future__ import annotations

import os
import sys

import numpy as np


def cmd_validate_geometry(args) -> int:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from simulator.device import paraboloid_mesh, trace_phi
    from simulator.geometry import DeviceGeometry
    from simulator.io import atomic_path, write_json

    g = DeviceGeometry(focal_length_mm=args.focal_length, hole_radius_mm=args.hole_radius)
    os.makedirs(args.out, exist_ok=True)
    main = trace_phi(g, n_rays=args.rays, rings=args.rings, segments=args.segments)
    conv = []
    for rings, seg in ((40, 64), (80, 128), (160, 256), (320, 512)):
        r = trace_phi(g, n_rays=min(args.rays, 5000), rings=rings, segments=seg)
        conv.append({"rings": rings, "segments": seg,
                     "phi_max_error_deg": float(r["error_deg"].max())})
    out = {
        "device": g.to_dict(),
        "mirror_tessellation": {"rings": args.rings, "segments": args.segments},
        "phi_max_error_deg": float(main["error_deg"].max()),
        "phi_rms_error_deg": float(np.sqrt(np.mean(main["error_deg"] ** 2))),
        "theta_range_traced_deg": [float(np.degrees(main["theta"].min())),
                                   float(np.degrees(main["theta"].max()))],
        "theta_min_deg": g.theta_min_deg, "theta_max_deg": g.theta_max_deg,
        "ideal_focus_miss_mm": {"max": float(main["miss_mm"].max()),
                                "rms": float(np.sqrt(np.mean(main["miss_mm"] ** 2)))},
        "tessellation_convergence": conv,
        "rays": int(main["theta"].size),
        "not_yet": ["field homogeneity and angular error vs roughness α and f",
                    "calibrated_device_vs_distant", "focus spot of the rough mirror"],
    }
    mesh = paraboloid_mesh(g, rings=args.rings, segments=args.segments)
    with atomic_path(os.path.join(args.out, "mirror.ply"), suffix=".ply") as tmp:
        mesh.export(tmp, file_type="ply")
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    axes[0].plot(np.degrees(main["theta"]), main["error_deg"], ".", ms=1)
    axes[0].set(xlabel="θ [deg]", ylabel="|traced − Φ⁻¹| [deg]",
                title=f"Φ through the mirror mesh ({args.rings}×{args.segments})")
    axes[1].loglog([c["rings"] for c in conv], [c["phi_max_error_deg"] for c in conv], "o-")
    axes[1].axhline(0.05, color="r", ls="--", label="0.05° bound")
    axes[1].set(xlabel="rings (segments = 1.6 × rings)", ylabel="max error [deg]",
                title="tessellation convergence")
    axes[1].legend()
    with atomic_path(os.path.join(args.out, "phi_error.png"), suffix=".png") as tmp:
        fig.savefig(tmp, dpi=100, bbox_inches="tight", format="png")
    plt.close(fig)
    write_json(os.path.join(args.out, "geometry.json"), out)
    if not args.quiet:
        print(f"phi_max_error_deg = {out['phi_max_error_deg']:.5f} over {out['rays']} rays; "
              f"wrote {args.out}/geometry.json", file=sys.stderr)
    return 0
