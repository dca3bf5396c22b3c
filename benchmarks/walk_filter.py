"""The full transport with the walk's pass filtered, per cap and class, against the
event-converged reference: ``python -m benchmarks.walk_filter --out out/bench``.

Per scene (``--scenes``: the default board and the suite's glossy scenes) and size
(``--sizes`` 32, 48, 96), one-pass basis series (all 60 caps), two seeds each:

- the reference: 5 scattering events, the walk through the objects, unfiltered, at
  ``--ref-spp`` (the camera side of the full transport; 5 events are within 0.25 % of 4 per
  ring, tests/test_device_rung.py);
- :data:`benchmarks.full_transport.FULL`: 4 events, the walk through the objects, its
  pass filtered (``walk_filter`` 2 px) at ``--spp``;
- the commands' default (2 events, the walk on the mirror) at ``--spp``.

Per cap j and class c: the bias b = mean_c(x_j)/mean_c(ref_j) − 1 and its SE from the two
seeds of each side (half their difference per side, in quadrature: one degree of freedom
each); a cap is *beyond* where |b| > max(2 %, 3 SE). Writes ``OUT/walk_filter.json``: per
scene, size, transport and class the worst |b| (its cap and SE), the caps beyond, and the
seconds of each render.
"""
from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

SCENES = ("pcb", "two_paints", "brushed_aluminium")


def scene_of(name: str, res: int):
    """(scene, labels, classes) of the suite scene ``name`` on the device rung at res²."""
    from catadioptric.pipeline.request import configure
    from catadioptric.pipeline.setup import build_setup
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    cfg = configure(os.path.join(root, "scenes", "suite", f"{name}.toml")).replace(
        camera={"resolution": res})
    setup = build_setup(cfg, rung="device")
    return setup.scene, setup.labels, list(setup.classes)


def per_cap(images, labels, k) -> np.ndarray:
    """(seeds, m) class means of class k."""
    return np.asarray(images, np.float64)[:, :, labels == k].mean(2)


def compare(x, ref, labels, classes) -> dict:
    out = {}
    for k, name in enumerate(classes):
        if not np.any(labels == k):
            continue
        a, r = per_cap(x, labels, k), per_cap(ref, labels, k)
        b = a.mean(0) / r.mean(0) - 1
        se = np.sqrt((0.5 * (a[0] - a[1])) ** 2 + (0.5 * (r[0] - r[1])) ** 2) / r.mean(0)
        beyond = np.abs(b) > np.maximum(0.02, 3 * se)
        j = int(np.argmax(np.abs(b)))
        out[name] = {"worst": float(b[j]), "worst_cap": j, "worst_se": float(se[j]),
                     "caps_beyond": [int(i) for i in np.flatnonzero(beyond)],
                     "bias": [round(float(v), 5) for v in b],
                     "se": [round(float(v), 5) for v in se]}
    return out


def main(argv=None) -> int:
    from catadioptric.simulator.files.io import write_json
    from catadioptric.simulator.rendering.render import OnePassRenderer

    from .full_transport import FULL
    from .render_rates import machine
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/bench")
    ap.add_argument("--scenes", default=",".join(SCENES))
    ap.add_argument("--sizes", default="32,48,96")
    ap.add_argument("--spp", type=int, default=512)
    ap.add_argument("--ref-spp", type=int, default=2048)
    a = ap.parse_args(argv)
    log = lambda *m: print(*m, file=sys.stderr, flush=True)  # noqa: E731
    result = {"machine": machine(), "created": time.strftime("%Y-%m-%d"),
              "command": "python -m benchmarks.walk_filter --out out/bench",
              "settings": vars(a), "full": FULL, "scenes": {}}
    for name in a.scenes.split(","):
        for res in (int(v) for v in a.sizes.split(",")):
            scene, labels, classes = scene_of(name, res)
            full = {"object_interreflection": True}
            runs = {"reference (5 events)": ({**full, "mirror_scatters": 5}, a.ref_spp),
                    FULL: ({**full, "mirror_scatters": 4, "walk_filter": 2,
                            "labels": labels}, a.spp),
                    "default (2 events, the walk on the mirror)": ({"mirror_scatters": 2},
                                                                   a.spp)}
            images, seconds = {}, {}
            for run, (options, spp) in runs.items():
                imgs, ts = [], []
                for seed in (1, 2):
                    t0 = time.perf_counter()
                    imgs.append(OnePassRenderer(scene, spp=spp, seed=seed, **options)
                                .render_basis())
                    ts.append(time.perf_counter() - t0)
                images[run], seconds[run] = np.array(imgs), ts
                log(f"{name} {res}²: {run} at spp {spp}: {np.mean(ts):.0f} s per render")
            ref = images["reference (5 events)"]
            entry = {"classes": classes, "seconds": seconds,
                     "transports": {run: compare(images[run], ref, labels, classes)
                                    for run in runs if not run.startswith("reference")}}
            for run, per in entry["transports"].items():
                log(f"  {run}: " + ", ".join(
                    f"{c} worst {v['worst']:+.2%} ± {v['worst_se']:.2%} (cap {v['worst_cap']}),"
                    f" {len(v['caps_beyond'])} beyond" for c, v in per.items()))
            result["scenes"].setdefault(name, {})[str(res)] = entry
            write_json(os.path.join(a.out, "walk_filter.json"), result)
    print(table(result))
    return 0


def table(result) -> str:
    lines = ["| scene | size | transport | class | worst bias ± SE (cap) | caps beyond "
             "max(2 %, 3 SE) |", "| --- | --- | --- | --- | --- | --- |"]
    for name, sizes in result["scenes"].items():
        for res, entry in sizes.items():
            for run, per in entry["transports"].items():
                for c, v in per.items():
                    lines.append(f"| {name} | {res}² | {run} | {c} | {v['worst']:+.2%} ± "
                                 f"{v['worst_se']:.2%} ({v['worst_cap']}) | "
                                 f"{len(v['caps_beyond'])} of {len(v['bias'])} |")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
