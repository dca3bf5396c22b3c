"""``catadioptric export-patterns --patterns w.json --out DIR``: a weights file's captures as
the images a real projector shows (:mod:`catadioptric.pipeline.projector_images`): one
grayscale PNG of drive levels per capture (a signed row's ± parts as two files), at the
projector's native resolution and bit depth, through Φ, the calibration and the γ the
projector is linearised for; and ``DIR/manifest.json``, the order a capture script follows
(file, part, row, side, scale, and from a capture model each capture's exposure [t_FW] and
frames), with the projector, the device and the basis the images are for."""
from __future__ import annotations

import hashlib
import os
import sys

from catadioptric.output.paths import check_output_dir


def projector_settings(args, info: dict, cfg) -> tuple[float, int, str]:
    """(γ, bits, where they came from): the flags, else the weights file's capture model
    (where it records an 8- or 16-bit projector), else the scene's ``[projector]`` γ and
    8 bits."""
    recorded = (info.get("capture_model") or {}).get("projector") or {}
    if recorded.get("bits") in (8, 16):
        gamma, bits, source = float(recorded["gamma"]), int(recorded["bits"]), \
            f"the capture model of {args.patterns}"
    else:
        gamma, bits, source = float(cfg.projector.gamma), 8, "the scene's [projector] γ, 8 bits"
    if args.gamma is not None or args.bits is not None:
        gamma = gamma if args.gamma is None else float(args.gamma)
        bits = bits if args.bits is None else int(args.bits)
        source = f"the flags and {source}"
    return gamma, bits, source


def cmd_export_patterns(args) -> int:
    from catadioptric.simulator.errors import InputError
    from catadioptric.simulator.files.io import write_json

    from catadioptric.simulator.files.images import write_png
    from catadioptric.output.results import versions
    from catadioptric.pipeline.pattern_files import parse_patterns
    from catadioptric.pipeline.projector_images import drive_levels, export_plan, \
        projector_raster
    from catadioptric.pipeline.request import configure
    out = check_output_dir(args.out, what="--out")
    spec = args.patterns
    if not (spec == "uniform" or spec.startswith("basis:") or os.path.isfile(spec)):
        raise InputError(f"--patterns {spec}: no such weights file")
    cfg = configure(args.scene)
    patterns, info = parse_patterns(spec, cfg.basis.patterns(cfg.device))
    gamma, bits, source = projector_settings(args, info, cfg)
    n = args.resolution or cfg.optics.projector_resolution
    raster, cal = projector_raster(cfg, resolution=n)
    plan = export_plan(patterns, info)
    os.makedirs(out, exist_ok=True)
    width = len(str(len(plan) - 1))
    for entry, p in zip(plan, patterns):
        entry["file"] = f"{entry['index']:0{width}d}_{p.name}.png".replace("/", "_")
        levels = drive_levels(p, raster, cal, gamma=gamma, bits=bits)
        write_png(os.path.join(out, entry["file"]), levels)
        entry["max_level"] = int(levels.max())
    source_hash = None
    if os.path.isfile(spec):
        with open(spec, "rb") as f:
            source_hash = hashlib.sha256(f.read()).hexdigest()
    write_json(os.path.join(out, "manifest.json"), {
        "format": "catadioptric projector images 1",
        "patterns": os.path.abspath(spec) if os.path.isfile(spec) else spec,
        "patterns_sha256": source_hash,
        "projector": {"resolution": n, "bits": bits, "gamma": gamma, "source": source,
                      "half_width_mm": raster.half_width_mm, "pixel_mm": raster.pixel_mm,
                      "levels": f"round(T^(1/γ)·{2 ** bits - 1}), T = L(Φ⁻¹(p))·c(θ(p)) "
                                "clipped to [0, 1]: the lens-plane image, row 0 at y = −R, "
                                "column 0 at x = −R"},
        "device": cfg.device.to_dict(), "basis": info.get("basis") or
        cfg.basis.patterns(cfg.device).to_dict(),
        "captures": plan, "versions": versions()})
    if not args.quiet:
        print(f"wrote {len(plan)} projector images ({n}² px, {bits} bit, γ {gamma:g} from "
              f"{source}) and manifest.json in {out}", file=sys.stderr)
    return 0


__all__ = ["cmd_export_patterns"]
