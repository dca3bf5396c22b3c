"""``catadioptric validate-geometry``: the device of a scene file checked by tracing and
rendering its scene (:mod:`catadioptric.device.checks`), with charts (:mod:`catadioptric.device.figures`).

Writes ``DIR/geometry.json``, ``DIR/calibration.json``, ``DIR/mirror.ply`` and the charts
``phi_error.png``, ``field.png``, ``angular_error.png``, ``calibration.png``.
"""
from __future__ import annotations

import os
import sys
import time


def cmd_validate_geometry(args) -> int:
    from catadioptric.simulator.optics.device import paraboloid_mesh
    from catadioptric.simulator.files.io import atomic_path, write_json

    from catadioptric.output.paths import check_output_dir
    from catadioptric.pipeline.request import scene_config

    t0 = time.perf_counter()
    out = check_output_dir(args.out, what="--out")
    cfg = scene_config(args)  # a bad scene file is reported before the renderer loads
    from catadioptric.device.checks import validate_device
    from catadioptric.device.figures import write_charts
    cfg = cfg.replace(optics={"mirror_rings": args.rings, "mirror_segments": args.segments,
                              "mirror_alpha": args.alpha})
    g, optics = cfg.device, cfg.optics
    basis = cfg.basis.patterns(g)
    log = (lambda msg: None) if args.quiet else (
        lambda msg: print(msg, file=sys.stderr, flush=True))
    checked = validate_device(g, optics, basis, rays=args.rays, quick=bool(args.quick), log=log)
    res = checked["results"]
    os.makedirs(out, exist_ok=True)
    mesh = paraboloid_mesh(g, rings=optics.mirror_rings, segments=optics.mirror_segments)
    with atomic_path(os.path.join(out, "mirror.ply"), suffix=".ply") as tmp:
        mesh.export(tmp, file_type="ply")
    res["charts"] = write_charts(out, checked["parts"], geometry=g, optics=optics, basis=basis)
    write_json(os.path.join(out, "calibration.json"),
               {"device": g.to_dict(), "optics": optics.to_dict(), **res["calibration"]})
    write_json(os.path.join(out, "geometry.json"), res)
    log(f"phi_max_error_deg = {res['phi_max_error_deg']:.5f}; calibrated_device_vs_distant "
        f"max {res['calibrated_device_vs_distant_max']:.4f}; wrote {out}/geometry.json "
        f"({time.perf_counter() - t0:.0f} s)")
    return 0 if res["passed"] else 1
