"""``catadioptric stability``: every stability map (:mod:`.stability`) of a scene, with
charts (:mod:`.stability.figures`): ``DIR/stability.json`` (with ``boundaries``: one entry
per map), ``DIR/map_<x>_<name>.json`` and ``.png`` per map, and ``DIR/rung_errors.json``
(map c: the distant rung's error against the device by object radius, for
``render --rung auto``)."""
from __future__ import annotations

import argparse
import os
import sys

from catadioptric.output.paths import check_output_dir


def _grid(cast=float, kind="numbers"):
    """An argparse type: a comma-separated, non-empty grid of ``cast`` values."""
    def parse(s):
        try:
            vals = tuple(cast(x) for x in s.split(",") if x.strip())
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected comma-separated {kind}, got {s!r}")
        if not vals:
            raise argparse.ArgumentTypeError("the grid has no points")
        return vals
    return parse


def add_arguments(p):
    p.add_argument("--scene", default=None, help="TOML scene file (default: the built-in PCB)")
    p.add_argument("--out", default="out/stability", help="output folder")
    p.add_argument("--quick", action="store_true",
                   help="coarse grids and small images, for tests and a first look "
                        "(about a minute on 2 cores)")
    p.add_argument("--maps", default=None, help="which maps, e.g. 'abg' (default: all of a–g)")
    p.add_argument("--rung", default=None, choices=["distant", "device", "auto"],
                   help="the rung of maps a, b, d–g (default: the scene file's [render] rung, "
                        "auto: the device for the built-in board); map c compares the two")
    p.add_argument("--read-noise", type=_grid(), default=None,
                   help="read noise grid [e⁻ RMS], comma-separated")
    p.add_argument("--full-well", type=_grid(), default=None,
                   help="full well grid [e⁻], comma-separated")
    p.add_argument("--bits", type=_grid(int, "integers"), default=None,
                   help="projector bit depths (1–16)")
    p.add_argument("--gamma-mismatch", type=_grid(), default=None,
                   help="true γ / assumed γ − 1, comma-separated (e.g. -0.1,0,0.1)")
    p.add_argument("--draws", type=int, default=None, help="camera-noise draws (>= 20)")
    p.add_argument("--budget", type=float, default=None,
                   help="total exposure in full-well exposures of the reference pixel")
    p.add_argument("--fda-shrinkage", type=float, default=None,
                   help="FDA shrinkage γ in [0, 1] of every map except (d), which varies it "
                        "(default 0.3, the demo's)")
    p.add_argument("--quiet", action="store_true",
                   help="no progress output (errors and the final line still print)")


def cmd_stability(args) -> int:
    from catadioptric.stability.config import StabilityConfig

    overrides = {k: v for k, v in (("maps", args.maps), ("read_noise", args.read_noise),
                                   ("full_well", args.full_well), ("bits", args.bits),
                                   ("gamma_mismatch", args.gamma_mismatch),
                                   ("draws", args.draws), ("budget", args.budget),
                                   ("fda_shrinkage", args.fda_shrinkage))
                 if v is not None}
    sc = (StabilityConfig.quick(**overrides) if args.quick
          else StabilityConfig(**overrides)).check()
    out = check_output_dir(args.out, what="--out")
    from catadioptric.pipeline.request import configure
    from catadioptric.pipeline.rung import resolve_rung
    cfg, rung_choice = resolve_rung(configure(args.scene, rung=args.rung), quiet=args.quiet)
    from catadioptric.simulator.files.io import write_json

    from catadioptric.stability.runner import run_stability
    from catadioptric.stability.figures import NAMES, write_charts
    log = (lambda *a: None) if args.quiet else (
        lambda *a: print(*a, file=sys.stderr, flush=True))
    result = run_stability(cfg, sc, log=log)
    os.makedirs(out, exist_ok=True)
    result = merge_previous(out, result, cfg)
    result["charts"] = write_charts(out, result)
    for letter, r in result["maps"].items():
        write_json(os.path.join(out, f"map_{letter}_{NAMES[letter]}.json"), r)
    if "c" in result["maps"]:
        write_json(os.path.join(out, "rung_errors.json"), {
            "table": result["maps"]["c"]["rung_error_table"],
            "meaning": "relative RMS difference of the distant rung's basis series against "
                       "the device's, over a disk of the given radius [mm] at F, per focal "
                       "length f [mm] and mirror roughness α",
            "scene_file": cfg.scene_file, "quick": bool(args.quick)})
    result["scene_file"] = cfg.scene_file
    result["rung"], result["rung_choice"] = cfg.render.rung, rung_choice
    write_json(os.path.join(out, "stability.json"), result)
    if not args.quiet:
        from catadioptric.output.results import table
        rows = [[k, b.get("axis"), b.get("method"), _fmt(b.get("value")),
                 _fmt(b.get("uncertainty"))] for k, b in result["boundaries"].items()]
        print(table(["map", "axis", "method", "boundary", "uncertainty"], rows,
                    "where each method fails"), file=sys.stderr)
        print(f"wrote {out}/stability.json ({result['timings_s']['total']:.0f} s)",
              file=sys.stderr)
    return 0


def merge_previous(out, result, cfg) -> dict:
    """A run of some maps into a folder holding a previous run of the same scene on the same
    rung keeps the other maps (each map records its own configuration and time)."""
    import json
    path = os.path.join(out, "stability.json")
    if not os.path.isfile(path):
        return result
    with open(path, encoding="utf-8") as f:
        old = json.load(f)
    if old.get("scene_file") != cfg.scene_file or old.get("rung", "distant") != cfg.render.rung:
        return result  # another scene, or another rung (runs before the rung was recorded:
        # the distant rung)
    maps = {**old.get("maps", {}), **result["maps"]}
    timings = {**old.get("timings_s", {}), **result["timings_s"]}
    timings["total"] = round(sum(v for k, v in timings.items() if k != "total"), 1)
    configs = {**old.get("map_configs", {k: old.get("config") for k in old.get("maps", {})}),
               **{k: result["config"] for k in result["maps"]}}
    return {**result, "maps": maps, "boundaries": {k: v["boundary"] for k, v in maps.items()},
            "timings_s": timings, "map_configs": configs,
            "render": result.get("render") or old.get("render")}


def _fmt(v):
    if isinstance(v, float):
        return f"{v:.3g}"
    if isinstance(v, list):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return str(v)
