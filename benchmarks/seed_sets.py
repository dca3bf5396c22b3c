"""Caps beyond the bound by chance or by bias: independent sets of seeds, every pairing:
``python -m benchmarks.seed_sets --out out/bench`` (``--scene pcb --res 32``).

The transport ladder compares every rung with one reference, and its rungs share seeds, so
a fluctuation of the reference (or of seeds 1–2) at one cap shows on every rung alike. Here
the scene file's default transport (``[render]``) and the reference (7 events, the walk
through the objects, unfiltered, spp 2048) are each rendered in ``--sets`` independent sets
of ``--seeds`` seeds, and every set of the one is held against every set of the other by the
ladder's rule (:func:`benchmarks.percap.bias`: caps beyond max(2 %, 3 SE), and how many
chance alone puts there). A cap beyond in every pairing is the transport's bias; one beyond
with one set only is that set's fluctuation. Writes ``OUT/seed_sets_<scene>_<res>.json``.
"""
from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np


def main(argv=None) -> int:
    from catadioptric.pipeline.renderers import device_transport
    from catadioptric.simulator.files.io import write_json
    from catadioptric.simulator.rendering.render import OnePassRenderer

    from .percap import bias
    from .render_rates import machine
    from .transport_ladder import REFERENCE_EVENTS, scene_of
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/bench")
    ap.add_argument("--scene", default="pcb")
    ap.add_argument("--res", type=int, default=32)
    ap.add_argument("--sets", type=int, default=2)
    ap.add_argument("--seeds", type=int, default=8, help="seeds per set")
    ap.add_argument("--spp", type=int, default=512)
    ap.add_argument("--ref-spp", type=int, default=2048)
    a = ap.parse_args(argv)
    if a.sets < 2 or a.seeds < 2:
        raise SystemExit("--sets and --seeds must be ≥ 2")
    log = lambda *m: print(*m, file=sys.stderr, flush=True)  # noqa: E731
    scene, labels, classes, s = scene_of(a.scene, a.res)
    options = device_transport(s, labels)
    seeds = {side: [[1000 * i + off + j for j in range(1, a.seeds + 1)]
                    for i in range(1, a.sets + 1)]
             for side, off in (("default", 0), ("reference", 500))}
    t0 = time.perf_counter()
    default = [np.array([OnePassRenderer(scene, spp=a.spp, seed=s, **options).render_basis()
                         for s in set_]) for set_ in seeds["default"]]
    t1 = time.perf_counter()
    ref = [np.array([OnePassRenderer(scene, spp=a.ref_spp, seed=s,
                                     mirror_scatters=REFERENCE_EVENTS,
                                     object_interreflection=True).render_basis()
                     for s in set_]) for set_ in seeds["reference"]]
    t2 = time.perf_counter()
    log(f"{a.scene} {a.res}²: default {t1 - t0:.0f} s, reference {t2 - t1:.0f} s")
    pairs = []
    for i, x in enumerate(default):
        for k, r in enumerate(ref):
            per = bias(x, r, labels, classes, x_filter_px=options.get("walk_filter", 0))
            pairs.append({"default_set": i + 1, "reference_set": k + 1, "classes": {
                c: {key: v[key] for key in ("caps_beyond", "expected_beyond", "worst",
                                            "worst_se", "worst_cap")}
                | {"beyond": [(j, v["bias"][j], v["se"][j]) for j in v["caps_beyond"]]}
                for c, v in per.items()}})
            log(f"  default set {i + 1} / reference set {k + 1}: " + "; ".join(
                f"{c} {len(v['caps_beyond'])} beyond ({v['expected_beyond']:.1f} by chance)"
                + "".join(f", cap {j} {b:+.1%} ± {e:.1%}" for j, b, e in
                          pairs[-1]["classes"][c]["beyond"]) for c, v in per.items()))
    result = {"machine": machine(), "created": time.strftime("%Y-%m-%d"),
              "command": f"python -m benchmarks.seed_sets --out out/bench --scene {a.scene} "
                         f"--res {a.res}", "settings": vars(a), "transport": {
                  k: v for k, v in options.items() if k != "labels"},
              "reference_events": REFERENCE_EVENTS,
              "seeds": seeds,
              "seconds": {"default": t1 - t0, "reference": t2 - t1}, "pairs": pairs}
    path = os.path.join(a.out, f"seed_sets_{a.scene}_{a.res}.json")
    write_json(path, result)
    print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
