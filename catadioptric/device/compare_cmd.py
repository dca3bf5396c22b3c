"""``catadioptric compare --captured C.exr --simulated S.exr --out DIR``: a captured series
(``import``) against the simulation of its scene (``render`` of the scene at the captures'
size and basis), after one global gain (:mod:`catadioptric.pipeline.comparison`): per cap
and class the captured/simulated ratio ± SE and the caps that disagree beyond noise and
the tolerance, in ``DIR/compare.json`` and ``cap_ratios.png``; the residual images in
``residuals.exr`` and their RMS over the caps in ``residual_rms.png``."""
from __future__ import annotations

import os
import sys

import numpy as np

from catadioptric.output.paths import check_output_dir


def cmd_compare(args) -> int:
    from catadioptric.simulator.errors import InputError
    from catadioptric.simulator.files.exr import read_series, write_series
    from catadioptric.simulator.files.io import write_json

    from catadioptric.output import figures
    from catadioptric.output.results import table, versions
    from catadioptric.pipeline.comparison import check_comparable, compare_series
    out = check_output_dir(args.out, what="--out")
    C, names, labels, cmeta = read_series(args.captured)
    if len(args.simulated) > 2:
        raise InputError("--simulated takes one series, or two of independent seeds")
    S, _, slabels, smeta = read_series(args.simulated[0])
    check_comparable(cmeta, smeta, C, S, captured=args.captured, simulated=args.simulated[0])
    S2 = None
    if len(args.simulated) == 2:
        S2, _, _, meta2 = read_series(args.simulated[1])
        check_comparable(cmeta, meta2, C, S2, captured=args.captured,
                         simulated=args.simulated[1])
        if meta2.get("seed") is not None and meta2.get("seed") == smeta.get("seed"):
            raise InputError(f"--simulated: {args.simulated[0]} and {args.simulated[1]} have "
                             "the same seed; their difference would not be noise")
    if labels is None:
        raise InputError(f"--captured {args.captured} has no label channel (import it with "
                         "--labels)")
    classes = cmeta.get("classes") or [f"class_{k}" for k in range(int(labels.max()) + 1)]
    result, residual = compare_series(C, S, labels, classes, tolerance=args.tolerance, S2=S2)
    os.makedirs(out, exist_ok=True)
    write_series(os.path.join(out, "residuals.exr"), residual, list(names), labels=labels,
                 metadata={"format": "catadioptric residuals 1",
                           "captured": os.path.abspath(args.captured),
                           "simulated": [os.path.abspath(p) for p in args.simulated],
                           "units": "(captured − gain·simulated) / (gain · mean simulated "
                                    "of the cap)", "versions": versions()})
    field = (smeta.get("scene_config") or {}).get("camera", {}).get("field_mm", 18.0)
    rms = np.sqrt(np.mean(residual.astype(np.float64) ** 2, axis=0))
    figures.labelled_score(os.path.join(out, "residual_rms.png"), rms, labels, classes,
                           field_mm=field, title="RMS residual over the caps")
    figures.cap_ratios(os.path.join(out, "cap_ratios.png"), result,
                       title="captured against simulated")
    agree = [c for c in result["classes"] if not result["classes"][c]["disagreeing_caps"]]
    if slabels is not None and not np.array_equal(slabels >= 0, labels >= 0):
        result["note"] = ("the simulation's scored pixels differ from the captures' mask: "
                          "the captures' labels are used")
    write_json(os.path.join(out, "compare.json"), {
        **result, "captured": os.path.abspath(args.captured),
        "simulated": [os.path.abspath(p) for p in args.simulated], "versions": versions()})
    if not args.quiet:
        rows = [[c, v["pixels"], f"{v['ratio'][v['worst_cap']]:.3f} (cap {v['worst_cap']})",
                 len(v["disagreeing_caps"])] for c, v in result["classes"].items()]
        print(table(["class", "pixels", "worst ratio", "caps beyond"], rows,
                    f"captured / (gain {result['gain']:.4g} · simulated), tolerance "
                    f"{args.tolerance:.0%} or 3 SE"), file=sys.stderr)
        print(f"{len(agree)} of {len(result['classes'])} classes agree on every cap; wrote "
              f"compare.json, cap_ratios.png, residuals.exr, residual_rms.png in {out}",
              file=sys.stderr)
    return 0


__all__ = ["cmd_compare"]
