"""The full transport with the walk's pass filtered, per cap and class, against the
event-converged reference: ``python -m benchmarks.walk_filter --out out/bench``.

Per scene (``--scenes``: the default board and the suite's glossy scenes) and size
(``--sizes`` 32, 48, 96), one-pass basis series (all 60 caps), two seeds each:

- the reference: 5 scattering events, the walk through the objects, unfiltered, at
  ``--ref-spp`` (the camera side of the full transport; 5 events are within 0.25 % of 4 per
  ring, tests/test_device_rung.py);
- :data:`benchmarks.full_transport.FULL`: 4 events, the walk through the objects, its
  pass filtered (``walk_filter`` 2 px) at ``--spp``;
- the full transport at 3 events, filtered and not, and the commands' default
  (``default``: 2 events, the walk on the mirror), at ``--spp``.

The transports are named as ``benchmarks.full_transport``'s curves: ``--chart`` draws,
per class of the default board, each transport's time to a 2 % series at 128² (from
``full_transport.json``) against its worst cap's bias here (``transport_ladder.png``).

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
#: the commands' default transport (the name of benchmarks.full_transport's curve)
DEFAULT = "default"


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
    ap.add_argument("--chart", nargs=2, metavar=("WALK_FILTER_JSON", "FULL_TRANSPORT_JSON"),
                    help="draw OUT/transport_ladder.png from the two results and stop")
    a = ap.parse_args(argv)
    if a.chart:
        import json
        with open(a.chart[0]) as f, open(a.chart[1]) as g:
            print(chart(json.load(f), json.load(g),
                        os.path.join(a.out, "transport_ladder.png")))
        return 0
    log = lambda *m: print(*m, file=sys.stderr, flush=True)  # noqa: E731
    result = {"machine": machine(), "created": time.strftime("%Y-%m-%d"),
              "command": "python -m benchmarks.walk_filter --out out/bench",
              "settings": vars(a), "full": FULL, "scenes": {}}
    for name in a.scenes.split(","):
        for res in (int(v) for v in a.sizes.split(",")):
            scene, labels, classes = scene_of(name, res)
            full = {"object_interreflection": True}
            filt = {**full, "walk_filter": 2, "labels": labels}
            runs = {"reference (5 events)": ({**full, "mirror_scatters": 5}, a.ref_spp),
                    FULL: ({**filt, "mirror_scatters": 4}, a.spp),
                    "full, 3 events, walk filtered 2 px": ({**filt, "mirror_scatters": 3},
                                                           a.spp),
                    "full, 3 events": ({**full, "mirror_scatters": 3}, a.spp),
                    DEFAULT: ({"mirror_scatters": 2}, a.spp)}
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


def chart(d: dict, full_transport: dict, path: str) -> str:
    """Speed against accuracy per class of the default board: each transport's seconds to a
    2 % series at 128² (``full_transport.json``, one run) against its worst cap's |bias|
    from 5 events here ± its SE (one marker per size), the 2 % bound dashed. PNG,
    atomically."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from catadioptric.output.figures import save_figure
    board = d["scenes"]["pcb"]
    t2 = full_transport["seconds_to_2pct"]
    names = [n for n in next(iter(board.values()))["transports"] if t2.get(n)]
    classes = next(iter(board.values()))["classes"]
    fig, axes = plt.subplots(1, len(classes), figsize=(4.6 * len(classes), 4.2),
                             squeeze=False)
    marks = dict(zip(sorted(board, key=int), "os^"))
    for ax, cls in zip(axes[0], classes):
        for i, name in enumerate(names):
            for res, entry in board.items():
                v = entry["transports"][name].get(cls)
                if v is not None:
                    y, se = max(abs(v["worst"]), 1e-4), v["worst_se"]
                    ax.errorbar(t2[name], y, yerr=[[min(se, 0.9 * y)], [se]], color=f"C{i}",
                                marker=marks[res], alpha=0.8, ms=6, capsize=2, ls="")
        ax.axhline(0.02, color="k", lw=0.8, ls="--")
        ax.set(xscale="log", yscale="log", title=cls, ylabel="worst cap's |bias| from 5 events",
               xlabel="seconds to a 2 % series, 128²")
        ax.grid(alpha=0.3, which="both")
    handles = ([plt.Line2D([], [], marker="o", ls="", color=f"C{i}", label=n)
                for i, n in enumerate(names)]
               + [plt.Line2D([], [], marker=m, ls="", color="grey", label=f"{r}²")
                  for r, m in marks.items()])
    fig.legend(handles=handles, fontsize=7, loc="lower center", ncol=len(handles),
               bbox_to_anchor=(0.5, -0.08))
    fig.suptitle(f"the default board's transports: cost ({machine_words(full_transport)}) "
                 "against the worst cap's bias (dashed: 2 %)", fontsize=9)
    return save_figure(fig, path)


def machine_words(d: dict) -> str:
    m = d.get("machine", {})
    return f"{m.get('cpu', '?')}, {m.get('cores', '?')} cores"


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
