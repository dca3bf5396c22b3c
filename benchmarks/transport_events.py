"""How many scattering events the device's light needs, per class and per cap:
``python -m benchmarks.transport_events --out out/bench`` (``--sizes 32,48,96``).

The camera-side one-pass renderer (``device_field``) with its walk through every surface
(``object_interreflection = true``: object → object, object → mirror → object, mirror →
mirror) renders the 60-image basis series at 2, 3, 4 and 5 scattering events, the walk
sampled as the renderer samples it by default (the object branch, the split directions,
the merged vertices: :func:`~catadioptric.simulator.rendering.integrators.device_field.scatter_chain`),
the same walk at 3 events sampled by its BSDF alone (``plain``: how the walk through the
objects was estimated before, for its noise), and the commands' default transport
(``[render] mirror_scatters`` = 2, the walk on the mirror only), each with two seeds, on
the default board and the suite's glossy scenes (``two_paints``, ``brushed_aluminium``)
at 32² and 48² (and the board at 96² with ``--sizes``). Per class and per cap, every
configuration's class mean is compared with the 5-event one (relative difference, with
its SE from the two seeds of both sides):

- *convergence*: the fewest events (2–4) whose every cap is within 0.5 % of 5 events (or
  within 3 SE where the noise is larger), per class; none where even 4 events are not;
- *the default's bias*: the worst cap of each class against 5 events, with its SE — what
  the fast default leaves out, per cap, which the aggregate over caps hides;
- the time and the per-pixel noise of each configuration (the same spp), and their
  product time · noise² against the default's (the efficiency at matched noise), so that
  what an event costs is beside what it brings.

The 5-event camera side is the reference here; that it agrees with the light tracer
(``ptracer``, which shares no code with it) is the ladder's part (``benchmarks.ladder``).
Writes ``OUT/transport_events.json``.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCENES = ["scenes/pcb.toml", "scenes/suite/two_paints.toml",
          "scenes/suite/brushed_aluminium.toml"]
EVENTS = (2, 3, 4, 5)
#: converged: within this share of the 5-event mean, or within 3 SE where that is larger
TOLERANCE = 0.005


DEFAULT = "default (2 events, walk on the mirror)"
#: the walk through the objects at 3 events sampled by its BSDF alone (as before)
PLAIN = "3 events, plain walk through the objects"
PLAIN_WALK = {"vertex_mis": False, "object_branch": False, "object_splits": 0}


def through(k: int) -> str:
    """The name of the configuration with the walk through the objects at k events."""
    return f"{k} events, walk through the objects"


def configurations():
    """name → the one-pass renderer's transport options."""
    out = {DEFAULT: {"mirror_scatters": 2},
           PLAIN: {"mirror_scatters": 3, "object_interreflection": True,
                   "walk_options": PLAIN_WALK}}
    for k in EVENTS:
        out[through(k)] = {"mirror_scatters": k, "object_interreflection": True}
    return out


def setup_of(scene: str, res: int):
    from catadioptric.pipeline.request import configure
    from catadioptric.pipeline.setup import build_setup
    cfg = configure(os.path.join(ROOT, scene), res=res, rung="device")
    return build_setup(cfg)


def render_pair(setup, spp: int, options: dict):
    """Two independent one-pass renders (m, H, W) and the seconds of the second."""
    from catadioptric.simulator.rendering.render import OnePassRenderer
    OnePassRenderer(setup.scene, spp=4, seed=99, **options).render_basis()  # compile
    a = OnePassRenderer(setup.scene, spp=spp, seed=1, **options).render_basis()
    t0 = time.perf_counter()
    b = OnePassRenderer(setup.scene, spp=spp, seed=2, **options).render_basis()
    return a, b, time.perf_counter() - t0


def class_caps(a, b, labels, classes):
    """Per class: the mean over its pixels per cap (m,) of the two renders' mean and its SE
    (half their difference's mean: one degree of freedom)."""
    out = {}
    for k, name in enumerate(classes):
        sel = labels == k
        if sel.sum() < 20:
            continue
        ma, mb = a[:, sel].mean(1), b[:, sel].mean(1)
        out[name] = (0.5 * (ma + mb), 0.5 * np.abs(ma - mb))
    return out


def class_noise(a, b, labels, classes) -> dict:
    """Per class: one render's per-pixel noise, RMS over its pixels and the caps, relative
    to the class mean: sqrt(mean((a − b)²) / 2) / mean((a + b) / 2)."""
    out = {}
    for k, name in enumerate(classes):
        sel = labels == k
        if sel.sum() < 20:
            continue
        d = (a[:, sel] - b[:, sel]).astype(np.float64)
        out[name] = round(float(np.sqrt(np.mean(d ** 2) / 2) /
                                np.mean(0.5 * (a[:, sel] + b[:, sel]))), 5)
    return out


def compare(cfg_caps, ref_caps) -> dict:
    """Per class: the relative difference per cap against the reference, its SE, the worst
    cap and whether every cap is within the tolerance."""
    out = {}
    for name, (m, se) in cfg_caps.items():
        r, rse = ref_caps[name]
        d = m / r - 1
        s = np.sqrt(se ** 2 + rse ** 2) / r
        j = int(np.argmax(np.abs(d)))
        ok = np.abs(d) <= np.maximum(TOLERANCE, 3 * s)
        out[name] = {"worst_cap": j, "worst_cap_rel": round(float(d[j]), 5),
                     "worst_cap_se": round(float(s[j]), 5),
                     "class_mean_rel": round(float(m.sum() / r.sum() - 1), 5),
                     "caps_beyond_2pct": int(np.sum(np.abs(d) > np.maximum(0.02, 3 * s))),
                     "within_tolerance": bool(ok.all()),
                     "per_cap_rel": [round(float(x), 5) for x in d],
                     "per_cap_se": [round(float(x), 5) for x in s]}
    return out


def run(scenes, sizes, spp_at, log) -> list[dict]:
    rows = []
    for scene, res in [(sc, r) for sc in scenes for r in sizes if r in spp_at]:
        setup = setup_of(scene, res)
        labels = setup.labels
        spp = spp_at[res]
        caps, times, noise = {}, {}, {}
        for name, options in configurations().items():
            a, b, t = render_pair(setup, spp, options)
            caps[name] = class_caps(a, b, labels, setup.classes)
            noise[name] = class_noise(a, b, labels, setup.classes)
            times[name] = round(t, 2)
            log(f"{scene} {res}² spp {spp}: {name}: {t:.1f} s, noise {noise[name]}")
        ref = caps[through(EVENTS[-1])]
        result = {"scene": scene, "res": res, "spp": spp,
                  "pixels_per_class": {c: int((labels == k).sum())
                                       for k, c in enumerate(setup.classes)},
                  "seconds": times, "noise": noise,
                  # per class: (time · noise²) of the default over that of each
                  # configuration: > 1 where it reaches equal noise sooner
                  "efficiency_vs_default": {
                      k: {c: round(times[DEFAULT] * noise[DEFAULT][c] ** 2
                                   / (times[k] * noise[k][c] ** 2), 3)
                          for c in noise[k]} for k in noise},
                  "against_5_events": {}}
        for name in caps:
            result["against_5_events"][name] = compare(caps[name], ref)
        conv = {}
        for c in ref:
            # the fewest events below the reference's that are within it; None: not
            # even 4 (5 events may not be converged either)
            conv[c] = next((k for k in EVENTS[:-1] if result["against_5_events"][
                through(k)][c]["within_tolerance"]), None)
        result["events_to_converge"] = conv
        rows.append(result)
        for name in (DEFAULT, through(3)):
            d = result["against_5_events"][name]
            log(f"  converged (≤ {TOLERANCE:.1%} or 3 SE of 5 events) at: {conv}; {name}'s "
                "worst cap: " + ", ".join(f"{c} {v['worst_cap_rel']:+.2%} ± "
                                          f"{v['worst_cap_se']:.2%} (cap {v['worst_cap']})"
                                          for c, v in d.items()))
    return rows


def chart(d: dict, path: str) -> str:
    """Speed against accuracy, per class, from ``transport_events.json`` (``d``): for each
    scene and size, each transport's time at equal spp (relative to the default's) against
    its worst cap's |difference| from 5 events, the marker's size its per-pixel noise; one
    panel per scene. Written atomically to ``path`` (PNG)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from catadioptric.output.figures import save_figure
    scenes = list(dict.fromkeys(r["scene"] for r in d["rows"]))
    fig, axes = plt.subplots(1, len(scenes), figsize=(5.2 * len(scenes), 4.4), squeeze=False)
    names = [DEFAULT, PLAIN] + [through(k) for k in EVENTS[:-1]]
    marks = dict(zip(names, "os^vD"))
    for ax, scene in zip(axes[0], scenes):
        for r in (r for r in d["rows"] if r["scene"] == scene):
            t0 = r["seconds"][DEFAULT]
            for i, (cls, ref) in enumerate(r["against_5_events"][DEFAULT].items()):
                colour = f"C{i}"
                for name in names:
                    v = r["against_5_events"].get(name, {}).get(cls)
                    if v is None:
                        continue
                    ax.scatter(r["seconds"][name] / t0, max(abs(v["worst_cap_rel"]), 1e-4),
                               marker=marks[name], color=colour,
                               s=20 + 2000 * r["noise"][name][cls], alpha=0.7)
        classes = next(r for r in d["rows"] if r["scene"] == scene)["against_5_events"][DEFAULT]
        ax.legend(handles=[plt.Line2D([], [], marker="o", ls="", color=f"C{i}", label=c)
                           for i, c in enumerate(classes)], fontsize=7, loc="upper right")
        ax.axhline(0.02, color="k", lw=0.8, ls="--")
        ax.set(yscale="log", xlabel="time at equal spp ÷ the default's",
               ylabel="worst cap's |difference| from 5 events", title=os.path.basename(scene))
        ax.grid(alpha=0.3, which="both")
    handles = [plt.Line2D([], [], marker=marks[n], ls="", color="grey", label=n) for n in names]
    fig.legend(handles=handles, fontsize=7, loc="lower center", ncol=len(names),
               bbox_to_anchor=(0.5, -0.06))
    fig.suptitle("events and transports: cost against the worst cap's bias (all sizes; "
                 "marker size: noise; dashed: 2 %)", fontsize=9)
    return save_figure(fig, path)


def main(argv=None) -> int:
    from catadioptric.simulator.files.io import write_json

    from benchmarks.render_rates import machine
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", default="out/bench")
    p.add_argument("--quick", action="store_true", help="one scene at 24², few samples")
    p.add_argument("--sizes", default="32,48",
                   help="comma-separated sizes; 96 renders the default board alone, spp 512")
    p.add_argument("--append", action="store_true",
                   help="keep the rows of OUT/transport_events.json of other scenes and sizes")
    p.add_argument("--chart", metavar="JSON",
                   help="only draw OUT/transport_events.png from this transport_events.json")
    a = p.parse_args(argv)
    if a.chart:
        with open(a.chart) as fh:
            print(chart(json.load(fh), os.path.join(a.out, "transport_events.png")))
        return 0
    os.makedirs(a.out, exist_ok=True)

    def log(msg):
        print(msg, file=sys.stderr, flush=True)
    sizes = [int(x) for x in a.sizes.split(",")]
    if a.quick:
        rows = run(SCENES[:1], [24], {24: 64}, log)
    else:
        small = [r for r in sizes if r < 96]
        rows = run(SCENES, small, {r: 1024 for r in small}, log)
        if 96 in sizes:
            rows += run(SCENES[:1], [96], {96: 512}, log)
    path = os.path.join(a.out, "transport_events.json")
    if a.append and os.path.exists(path):
        with open(path) as fh:
            old = json.load(fh)["rows"]
        new = {(r["scene"], r["res"]) for r in rows}
        rows = [r for r in old if (r["scene"], r["res"]) not in new] + rows
    write_json(path, {
        "machine": machine(), "created": time.strftime("%Y-%m-%d"),
        "command": "python -m benchmarks.transport_events --out out/bench --sizes " + a.sizes,
        "tolerance": TOLERANCE, "reference": "camera side, one pass, 5 events, walk through "
        "the objects (two seeds)", "rows": rows})
    with open(path) as fh:
        chart(json.load(fh), os.path.join(a.out, "transport_events.png"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
