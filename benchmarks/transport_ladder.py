"""The transport ladder per cap and class, against a reference converged in events:
``python -m benchmarks.transport_ladder --out out/bench`` (``make bench``).

Per scene (``--scenes``: the default board and the suite's glossy scenes) and size
(``--sizes`` 32, 48, 96), one-pass basis series (all 60 caps):

- the reference: :data:`REFERENCE_EVENTS` scattering events, the walk through the objects,
  unfiltered, at ``--ref-spp``, seeds 101, 102, … (on the brushed part 7 events are within
  noise of 8, on the default board 4 of 5: docs/device-rung.md, "How many events");
- the rungs of the transport: the full transport (the walk through the objects) at 3, 4
  and 5 events with the walk's pass filtered over 5 × 5 px (``walk_filter`` 2), at 4 and 5
  unfiltered, and the old default (2 events, the walk on the mirror), at ``--spp``, seeds
  1 and 2; the entry names the one the scene's file renders by default (``[render]
  mirror_scatters``, ``object_interreflection``, ``walk_filter_px``), which is rendered
  with as many seeds as the reference (``--seeds`` per size: 8 at 32² and 48², 4 at 96²,
  where the tiles are four times as many); its two halves against each other check the SE
  (below).

Per cap j and class c: the bias b = mean_c(x_j)/mean_c(ref_j) − 1 and its SE from the seeds
of each side over tiles of 8 × 8 px (:mod:`benchmarks.percap`: N − 1 degrees of freedom per
tile); a cap is *beyond* where |b| > max(2 %, 3 SE), and ``expected_beyond`` is how many an
unbiased transport puts there by chance. The SE check: the default's second half of seeds
against its first, z = Δ/SE per cap and class, whose mean square is 1 where the SE is right
(``se_check``). Writes ``OUT/transport_ladder.json``: per scene, size, rung and class the
bias and SE of every cap, the worst cap, the caps beyond and expected beyond, each rung's
transport as fields (``transport``: events, the walk through the objects, the walk
filter's radius [px], spp, seeds) and the seconds of each render. ``--chart`` draws, per
class of the default board, each rung's time to a 2 % series at 128²
(``full_transport.json``) against its worst cap's bias here (``transport_ladder.png``).
"""
from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

SCENES = ("pcb", "two_paints", "brushed_aluminium")
#: scattering events of the reference (the walk through the objects, unfiltered)
REFERENCE_EVENTS = 7
#: the old default's name (benchmarks.full_transport's curve)
DEFAULT = "default"
OLD = "old default: 2 events, the walk on the mirror"


def filtered(k: int) -> str:
    return f"full, {k} events, walk filtered 2 px"


def unfiltered(k: int) -> str:
    return f"full, {k} events, unfiltered"


#: seeds per side of the reference and the default rung, per size (--seeds)
SEEDS = "32:8,48:8,96:4"


def suite_config(name: str):
    """The configuration of the suite scene ``name`` (``scenes/suite/NAME.toml``)."""
    from catadioptric.pipeline.request import configure
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    return configure(os.path.join(root, "scenes", "suite", f"{name}.toml"))


def scene_of(name: str, res: int):
    """(scene, labels, classes, settings) of the suite scene ``name`` on the device rung at
    res² (settings: the scene file's DemoSettings)."""
    from catadioptric.pipeline.series import DemoSettings
    from catadioptric.pipeline.setup import build_setup
    cfg = suite_config(name).replace(camera={"resolution": res})
    setup = build_setup(cfg, rung="device")
    return setup.scene, setup.labels, list(setup.classes), DemoSettings.from_scene(cfg)


def scene_facts(name: str) -> dict:
    """What the transport table matches a scene by: the suite scene ``name``'s materials,
    focal length [mm] and mirror α."""
    from catadioptric.pipeline.transport import scene_materials
    cfg = suite_config(name)
    return {"materials": list(scene_materials(cfg)), "focal_length_mm": cfg.device.focal_length_mm,
            "mirror_alpha": cfg.optics.mirror_alpha}


def rungs(labels, a) -> dict:
    """name → (the one-pass renderer's options, spp, its transport as fields: events,
    object_interreflection, walk_filter_px [px])."""
    full = {"object_interreflection": True}
    filt = {**full, "walk_filter": 2, "labels": labels}

    def fields(k, walk, filter_px):
        return {"events": k, "object_interreflection": walk, "walk_filter_px": filter_px}
    out = {f"reference ({REFERENCE_EVENTS} events)":
           ({**full, "mirror_scatters": REFERENCE_EVENTS}, a.ref_spp,
            fields(REFERENCE_EVENTS, True, 0))}
    for k in (3, 4, 5):
        out[filtered(k)] = ({**filt, "mirror_scatters": k}, a.spp, fields(k, True, 2))
    for k in (4, 5):
        out[unfiltered(k)] = ({**full, "mirror_scatters": k}, a.spp, fields(k, True, 0))
    out[OLD] = ({"mirror_scatters": 2}, a.spp, fields(2, False, 0))
    return out


def default_rung(settings, runs) -> str | None:
    """The name among ``runs`` (:func:`rungs`) of the rung the scene file's settings render
    by default (None where it is not on the ladder)."""
    want = {"events": settings.mirror_scatters,
            "object_interreflection": bool(settings.object_interreflection),
            "walk_filter_px": settings.walk_filter_px if settings.object_interreflection else 0}
    return next((n for n, (_, _, f) in list(runs.items())[1:] if f == want), None)


def seeds_per_size(text: str) -> dict:
    """``--seeds`` "32:8,48:8,96:4" → {32: 8, 48: 8, 96: 4} (each ≥ 4: two halves of ≥ 2)."""
    try:
        out = {int(r): int(n) for r, n in (p.split(":") for p in text.split(","))}
    except ValueError:
        raise SystemExit(f"--seeds: expected SIZE:N,… (e.g. {SEEDS}), got {text!r}") from None
    if any(n < 4 or n % 2 for n in out.values()):
        raise SystemExit(f"--seeds: N must be even and ≥ 4, got {text!r}")
    return out


def se_check(renders, labels, classes, filter_px) -> dict:
    """The default's second half of seeds against its first: per class, the mean of z²
    over the caps (z = Δ/SE, each half's SE from its own seeds), 1 where the SE is right."""
    from .percap import class_caps
    half = len(renders) // 2
    out = {}
    for k, name in enumerate(classes):
        if np.sum(labels == k) < 20:
            continue
        m1, s1, _ = class_caps(renders[:half], labels, k, filter_px=filter_px)
        m2, s2, _ = class_caps(renders[half:], labels, k, filter_px=filter_px)
        z = (m2 - m1) / np.sqrt(s1 ** 2 + s2 ** 2)
        out[name] = round(float(np.mean(z ** 2)), 3)
    return out


def main(argv=None) -> int:
    from catadioptric.simulator.files.io import write_json
    from catadioptric.simulator.rendering.render import OnePassRenderer

    from .percap import bias
    from .render_rates import machine
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/bench")
    ap.add_argument("--scenes", default=",".join(SCENES))
    ap.add_argument("--sizes", default="32,48,96")
    ap.add_argument("--spp", type=int, default=512)
    ap.add_argument("--ref-spp", type=int, default=2048)
    ap.add_argument("--seeds", default=SEEDS,
                    help="seeds per side of the reference and the default rung, per size")
    ap.add_argument("--table", metavar="LADDER_JSON",
                    help="write OUT/transport_ladder_table.json (the table the commands ship "
                         "as catadioptric/pipeline/data/transport_ladder.json) and stop")
    ap.add_argument("--chart", nargs=2, metavar=("LADDER_JSON", "FULL_TRANSPORT_JSON"),
                    help="draw OUT/transport_ladder.png from the two results and stop")
    a = ap.parse_args(argv)
    if a.table:
        import json
        from catadioptric.pipeline.transport import ladder_table
        with open(a.table) as f:
            ladder = json.load(f)
        path = os.path.join(a.out, "transport_ladder_table.json")
        write_json(path, ladder_table(ladder, {n: scene_facts(n) for n in ladder["scenes"]}))
        print(path)
        return 0
    if a.chart:
        import json
        with open(a.chart[0]) as f, open(a.chart[1]) as g:
            print(chart(json.load(f), json.load(g),
                        os.path.join(a.out, "transport_ladder.png")))
        return 0
    log = lambda *m: print(*m, file=sys.stderr, flush=True)  # noqa: E731
    result = {"machine": machine(), "created": time.strftime("%Y-%m-%d"),
              "command": "python -m benchmarks.transport_ladder --out out/bench",
              "settings": vars(a), "reference_events": REFERENCE_EVENTS, "scenes": {}}
    n_seeds = seeds_per_size(a.seeds)
    for name in a.scenes.split(","):
        for res in (int(v) for v in a.sizes.split(",")):
            scene, labels, classes, settings = scene_of(name, res)
            runs = rungs(labels, a)
            ref_name = next(iter(runs))
            default = default_rung(settings, runs)
            n = n_seeds.get(res, 4)
            images, seconds, transport = {}, {}, {}
            for run, (options, spp, fields) in runs.items():
                seeds = (list(range(101, 101 + n)) if run == ref_name else
                         list(range(1, 1 + n)) if run == default else [1, 2])
                imgs, ts = [], []
                for seed in seeds:
                    t0 = time.perf_counter()
                    imgs.append(OnePassRenderer(scene, spp=spp, seed=seed, **options)
                                .render_basis())
                    ts.append(time.perf_counter() - t0)
                images[run], seconds[run] = np.array(imgs), ts
                transport[run] = {**fields, "spp": spp, "seeds": seeds}
                log(f"{name} {res}²: {run} at spp {spp}: {np.mean(ts):.1f} s per render, "
                    f"{len(seeds)} seeds")
            ref = images[ref_name]
            entry = {"classes": classes, "default": default, "reference": ref_name,
                     "transport": transport, "seconds": seconds,
                     "rungs": {run: bias(images[run], ref, labels, classes,
                                         x_filter_px=runs[run][2]["walk_filter_px"])
                               for run in runs if run != ref_name}}
            if default is not None:
                entry["se_check"] = se_check(images[default], labels, classes,
                                             runs[default][2]["walk_filter_px"])
                log(f"  SE check (mean z², 1 if right) of {default}: {entry['se_check']}")
            for run, per in entry["rungs"].items():
                log(f"  {run}: " + ", ".join(
                    f"{c} worst {v['worst']:+.2%} ± {v['worst_se']:.2%} (cap {v['worst_cap']}),"
                    f" {len(v['caps_beyond'])} beyond ({v['expected_beyond']:.1f} by chance)"
                    for c, v in per.items()))
            result["scenes"].setdefault(name, {})[str(res)] = entry
            write_json(os.path.join(a.out, "transport_ladder.json"), result)
    print(table(result))
    return 0


def chart(d: dict, full_transport: dict, path: str) -> str:
    """Speed against accuracy per class of the default board: each transport's seconds to a
    2 % series at 128² (``full_transport.json``, one run) against its worst cap's |bias|
    from the reference here ± its SE (one marker per size), the 2 % bound dashed. PNG,
    atomically."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    from catadioptric.output.figures import save_figure
    board = d["scenes"]["pcb"]
    ref_events = d.get("reference_events", 5)
    t2 = dict(full_transport["seconds_to_2pct"])
    t2.setdefault(OLD, t2.get(DEFAULT))  # full_transport.json of before the switch
    names = [n for n in next(iter(board.values()))["rungs"] if t2.get(n)]
    classes = next(iter(board.values()))["classes"]
    fig, axes = plt.subplots(1, len(classes), figsize=(4.6 * len(classes), 4.2),
                             squeeze=False)
    marks = dict(zip(sorted(board, key=int), "os^"))
    for ax, cls in zip(axes[0], classes):
        for i, name in enumerate(names):
            for res, entry in board.items():
                v = entry["rungs"][name].get(cls)
                if v is not None:
                    y, se = max(abs(v["worst"]), 1e-4), v["worst_se"]
                    ax.errorbar(t2[name], y, yerr=[[min(se, 0.9 * y)], [se]], color=f"C{i}",
                                marker=marks[res], alpha=0.8, ms=6, capsize=2, ls="")
        ax.axhline(0.02, color="k", lw=0.8, ls="--")
        ax.set(xscale="log", yscale="log", title=cls,
               ylabel=f"worst cap's |bias| from {ref_events} events", xlabel="seconds to a 2 % series, 128²")
        ax.xaxis.set_major_formatter(matplotlib.ticker.ScalarFormatter())
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.set_xticks([t for t in (5, 10, 15, 20, 30, 45) if 0.8 * min(t2[n] for n in names)
                       <= t <= 1.25 * max(t2[n] for n in names)])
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


def beyond_corrected(v: dict, check: float | None, *, floor: float = 0.02,
                     n_se: float = 3.0) -> list[int]:
    """The caps of one class beyond max(floor, n_se SE) once its SE is scaled by the SE
    check's √(mean z²) where that is above 1 (the SE the check says it is)."""
    f = max(1.0, check or 1.0) ** 0.5
    return [j for j, (b, e) in enumerate(zip(v["bias"], v["se"]))
            if abs(b) > max(floor, n_se * f * e)]


def chance(v: dict) -> str:
    """" (x.x)": the caps expected beyond by chance, where the results have it."""
    e = v.get("expected_beyond")
    return "" if e is None else f" ({e:.1f})"


def corrected(v: dict, check: float) -> str:
    """"z² (n)": the SE check and the caps beyond with the SE it implies."""
    return f"{check} ({len(beyond_corrected(v, check))})"


def table(result) -> str:
    lines = ["| scene | size | rung | class | worst bias ± SE (cap) | caps beyond "
             "max(2 %, 3 SE) (by chance) | SE check (caps beyond with the SE it implies) |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    for name, sizes in result["scenes"].items():
        for res, entry in sizes.items():
            for run, per in entry["rungs"].items():
                default = run == entry.get("default")
                for c, v in per.items():
                    check = entry.get("se_check", {}).get(c) if default else None
                    lines.append(f"| {name} | {res}² | {run}{' (default)' if default else ''}"
                                 f" | {c} | {v['worst']:+.2%} ± {v['worst_se']:.2%} "
                                 f"({v['worst_cap']}) | {len(v['caps_beyond'])} of "
                                 f"{len(v['bias'])}{chance(v)} | "
                                 f"{'' if check is None else corrected(v, check)} |")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
