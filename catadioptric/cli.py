"""``catadioptric`` command line."""
from __future__ import annotations

import argparse
import sys


def _int_at_least(lo):
    """argparse type: an integer >= lo, with a message naming the bound."""
    def parse(s):
        try:
            v = int(s)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {s!r}")
        if v < lo:
            raise argparse.ArgumentTypeError(f"expected an integer >= {lo}, got {v}")
        return v
    return parse


_positive_int = _int_at_least(1)
_nonneg_int = _int_at_least(0)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="catadioptric", description=__doc__)
    p.add_argument("--variant", choices=["llvm_ad_mono", "cuda_ad_mono"], default=None,
                   help="Mitsuba variant (default: cuda_ad_mono where a CUDA GPU is present, "
                        "else llvm_ad_mono)")
    sub = p.add_subparsers(dest="command", required=True)
    d = sub.add_parser("demo", help="run the vertical slice on the default PCB")
    d.add_argument("--out", default="out/demo", help="output folder (default out/demo)")
    d.add_argument("--rung", default="distant", choices=["distant", "device"],
                   help="fidelity rung for all renders (default distant); device: projector "
                        "+ lens + mirror, and the gap to a distant-rung series")
    d.add_argument("--res", type=_positive_int, default=96, help="image size [px]")
    d.add_argument("--spp", type=_positive_int, default=64, help="samples per pixel")
    d.add_argument("--seed", type=_nonneg_int, default=1, help="render seed")
    d.add_argument("--m", type=_positive_int, default=60, help="number of basis patterns")
    d.add_argument("--delta", type=float, default=15.0, help="cap diameter δ [deg]")
    d.add_argument("--max-depth", type=_positive_int, default=2, help="path depth (2 = direct)")
    d.add_argument("--quiet", action="store_true", help="no progress output")

    rp = sub.add_parser("report", help="the paper's experiment in full + report.html "
                                       "(reuses the demo's series in --out)")
    rp.add_argument("--out", default="out/demo", help="output folder (default out/demo)")
    rp.add_argument("--fs-max", type=_positive_int, default=50, help="forward-selection steps")
    rp.add_argument("--pca-max", type=_positive_int, default=25, help="PCA components")
    rp.add_argument("--nmf-max", type=_positive_int, default=10, help="NMF components")
    rp.add_argument("--quiet", action="store_true")

    r = sub.add_parser("render", help="render an illumination series into one OpenEXR file")
    r.add_argument("--scene", default=None,
                   help="TOML scene config (default: the built-in defaults = scenes/pcb.toml)")
    r.add_argument("--patterns", default="basis:60",
                   help="'basis:N', 'uniform', or a file of weights over the basis (k × m)")
    r.add_argument("--delta", type=float, default=None, help="cap diameter δ [deg]")
    r.add_argument("--rung", default="distant", choices=["distant", "collimated", "device"],
                   help="distant: envmap (path/direct); device: projector + lens + mirror, "
                        "light tracing (spp × emitter_samples light paths per pixel); "
                        "collimated: directionalarea beam + mirror, light tracing")
    r.add_argument("--camera-side", action="store_true",
                   help="device/collimated rung with the ideal lens: render from the camera "
                        "side (mirror connection; spp × emitter_samples samples), same "
                        "physics, far less noise")
    r.add_argument("--res", type=_positive_int, default=None, help="image size [px]")
    r.add_argument("--spp", type=_positive_int, default=None, help="samples per pixel")
    r.add_argument("--seed", type=_nonneg_int, default=0, help="render seed")
    r.add_argument("--out", required=True, help="output .exr (written atomically)")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    cam = r.add_argument_group("camera and projector models (override [camera]/[projector])")
    cam.add_argument("--exposure", type=float, help="gain radiance → signal (1 = full scale)")
    cam.add_argument("--full-well", type=float, help="photo-electrons at full scale (shot noise)")
    cam.add_argument("--read-noise", type=float, help="read noise std, full-scale units")
    cam.add_argument("--bit-depth", type=int, help="ADC bits (0 = float)")
    cam.add_argument("--hdr", help="comma-separated exposures merged into one HDR image")
    cam.add_argument("--projector-gamma", type=float, help="native projector gamma")
    cam.add_argument("--projector-bits", type=int, help="projector quantisation (0 = none)")

    v = sub.add_parser("validate-geometry", help="check the device geometry by ray tracing")
    v.add_argument("--out", default="out/geometry", help="output folder")
    v.add_argument("--focal-length", type=float, default=50.0, help="mirror focal length f [mm]")
    v.add_argument("--hole-radius", type=float, default=13.0, help="hole radius [mm]")
    v.add_argument("--rings", type=_positive_int, default=160, help="mirror tessellation rings")
    v.add_argument("--segments", type=_positive_int, default=256, help="mirror segments")
    v.add_argument("--rays", type=_positive_int, default=20000, help="rays traced")
    v.add_argument("--alpha", type=float, default=None,
                   help="mirror GGX roughness α (default: DeviceOptics' 0.2)")
    v.add_argument("--quick", action="store_true",
                   help="fewer samples and chart points (for tests); the numbers are noisier")
    v.add_argument("--quiet", action="store_true")

    e = sub.add_parser("export", help="write the scene as plain Mitsuba XML + PLY meshes")
    e.add_argument("--scene", default=None, help="TOML scene config")
    e.add_argument("--out", required=True, help="output folder")
    e.add_argument("--quiet", action="store_true")

    i = sub.add_parser("info", help="print the metadata and channels of a series file")
    i.add_argument("file")
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    if args.variant:
        import os
        os.environ["CATADIOPTRIC_VARIANT"] = args.variant  # read by simulator.runtime
    try:
        if args.command == "demo":
            from .pipeline import DemoConfig, run_demo
            cfg = DemoConfig(resolution=args.res, spp=args.spp, seed=args.seed, m=args.m,
                             delta_deg=args.delta, max_depth=args.max_depth, rung=args.rung)
            run_demo(args.out, cfg, quiet=args.quiet)
        elif args.command == "report":
            from .report import ReportConfig, run_report
            run_report(args.out, cfg=ReportConfig(pca_max=args.pca_max, nmf_max=args.nmf_max,
                                                  fs_max=args.fs_max), quiet=args.quiet)
        elif args.command == "render":
            from .series_cmd import cmd_render
            return cmd_render(args)
        elif args.command == "validate-geometry":
            from .geometry_cmd import cmd_validate_geometry
            return cmd_validate_geometry(args)
        elif args.command == "export":
            from .series_cmd import cmd_export
            return cmd_export(args)
        elif args.command == "info":
            from .series_cmd import cmd_info
            return cmd_info(args)
    except (ValueError, TypeError, FileNotFoundError) as e:
        print(f"catadioptric: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("catadioptric: interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
