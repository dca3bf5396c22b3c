"""``docs/benchmarks.md`` written from the benchmark JSON: ``python -m benchmarks.docs``.

Reads every ``*.json`` under ``benchmarks/results/`` (``--results``): the files a benchmark
wrote and that were kept there (``render_rates.json`` from ``benchmarks.render_rates``), and
``recorded/*.json``, measurements kept in one schema — title, what, machine, measured,
command, tables (caption, header, rows), notes. Every section names the machine its numbers
were measured on; nothing is computed here, so the page says exactly what the JSON says.
"""
from __future__ import annotations

import argparse
import glob
import json
import os
import sys

from benchmarks.transport_events import DEFAULT, PLAIN, through

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RESULTS = os.path.join(ROOT, "benchmarks", "results")
PAGE = os.path.join(ROOT, "docs", "benchmarks.md")


def md_table(header, rows) -> list[str]:
    def cell(x):
        return str(x).replace("|", "\\|").replace("\n", " ")
    return (["| " + " | ".join(cell(h) for h in header) + " |",
             "| " + " | ".join("---" for _ in header) + " |"]
            + ["| " + " | ".join(cell(c) for c in r) + " |" for r in rows])


def machine_words(m) -> str:
    if isinstance(m, str):
        return m
    return (f"{m.get('cpu', 'unknown CPU')}, {m.get('cores', '?')} cores, "
            f"{'with' if m.get('avx512') else 'without'} AVX-512")


def recorded_section(d: dict, source: str) -> list[str]:
    """A measurement in the recorded schema."""
    for key in ("title", "machine", "tables"):
        if key not in d:
            raise SystemExit(f"{source}: no {key!r} (the recorded schema: title, what, "
                             "machine, measured, command, tables, notes)")
    out = [f"## {d['title']}", ""]
    if d.get("what"):
        out += [d["what"], ""]
    facts = [f"**Machine:** {machine_words(d['machine'])}"]
    if d.get("measured"):
        facts.append(f"**measured:** {d['measured']}")
    out += ["; ".join(facts) + ".", ""]
    if d.get("command"):
        out += [f"Reproduce: `{d['command']}`", ""]
    for t in d["tables"]:
        if t.get("caption"):
            out += [f"*{t['caption']}*", ""]
        out += md_table(t["header"], t["rows"]) + [""]
    for n in d.get("notes", []):
        out += [f"- {n}"]
    if d.get("notes"):
        out.append("")
    out += [f"Source: `{source}`", ""]
    return out


def render_rates_section(d: dict, source: str) -> list[str]:
    """``benchmarks.render_rates``: the size estimate's rates and its held-out checks."""
    out = ["## The size estimate's rates (`benchmarks.render_rates`)", "",
           "The estimate that `render` and `demo` print, and that refuses requests beyond "
           "an hour or 8 GB, is t = t₀ + work / rate per kind of render (work = pixels · "
           "spp · images, × emitter samples per pattern), fitted on two sizes of every "
           "shipped scene; the largest size of each is held out and estimated.", "",
           f"**Machine:** {machine_words(d['machine'])}; **measured:** {d.get('created', '')}.",
           "", f"Reproduce: `{d.get('command', 'python -m benchmarks.render_rates')}`", ""]
    out += md_table(["kind", "t₀ [s]", "rate [px·spp·image / s]"],
                    [[k, v["t0_s"], f"{v['rate_per_s']:.3g}"] for k, v in d["rates"].items()])
    out += ["", "*Held out: estimated against measured (wall clock of the command)*", ""]
    out += md_table(["kind", "scene", "px", "spp", "images", "estimated [s]", "measured [s]",
                     "ratio"],
                    [[h["kind"], h["scene"], f"{h['res']}²", h["spp"], h["images"],
                      h["estimated_s"], h["measured_s"], h["ratio"]] for h in d["held_out"]])
    out += ["", f"Worst held-out ratio: {d.get('worst_ratio')}.", "", f"Source: `{source}`", ""]
    return out




def transport_events_section(d: dict, source: str) -> list[str]:
    """``benchmarks.transport_events``: events to converge, the per-cap bias of the default
    and of the full transport at 3 events, and what each costs."""
    out = ["## How many scattering events the device's light needs "
           "(`benchmarks.transport_events`)", "",
           "The camera-side one pass with its walk through every surface at 2–5 events "
           "(sampled as the renderer samples it: the object branch, the split directions, "
           "the merged vertices), the same walk at 3 events sampled by its BSDF alone "
           "(*plain*: how it was estimated before), and the commands' default transport "
           "(2 events, the walk on the mirror only), each with two seeds, per class and per "
           f"cap against the 5-event render ({d.get('reference', '')}). *Converged*: every "
           f"cap within {d['tolerance']:.1%} of 5 events, or within 3 SE where the noise is "
           "larger. *Worst cap*: the cap of the class that a transport misses most, "
           "relative to 5 events, ± its SE; *caps beyond*: caps whose difference exceeds "
           "max(2 %, 3 SE); *noise*: one render's per-pixel noise, RMS over the class's "
           "pixels and the caps, relative to its mean, at the same spp; *efficiency*: "
           "time · noise² of the default over that of a transport (below 1: it needs that "
           "much more time for the default's noise).", "",
           f"**Machine:** {machine_words(d['machine'])}; **measured:** {d.get('created', '')}.",
           "", f"Reproduce: `{d.get('command', '')}`", ""]
    rows = []
    three = through(3)
    for r in d["rows"]:
        dflt, full = r["against_5_events"][DEFAULT], r["against_5_events"].get(three, {})
        secs = r["seconds"]
        eff = r["efficiency_vs_default"]
        for c, v in dflt.items():
            f3 = full.get(c)
            rows.append([r["scene"], f"{r['res']}² (spp {r['spp']})", c,
                         r["events_to_converge"].get(c) or "> 4 (4 is not within 5)",
                         f"{v['worst_cap_rel']:+.2%} ± {v['worst_cap_se']:.2%} "
                         f"(cap {v['worst_cap']}); {v['caps_beyond_2pct']}",
                         (f"{f3['worst_cap_rel']:+.2%} ± {f3['worst_cap_se']:.2%} "
                          f"(cap {f3['worst_cap']}); {f3['caps_beyond_2pct']}") if f3 else "",
                         f"{secs[three] / secs[DEFAULT]:.2f}" if three in secs else "",
                         f"{r['noise'][DEFAULT][c]:.2%}",
                         f"{r['noise'][three][c]:.2%}" if three in r["noise"] else "",
                         f"{eff[three][c]:.2f}" if three in eff else "",
                         f"{eff[PLAIN][c]:.3f}" if PLAIN in eff else ""])
    out += md_table(["scene", "size", "class", "events to converge",
                     "default: worst cap; caps beyond 2 %",
                     "3 events: worst cap; caps beyond 2 %", "time, 3 events ÷ default",
                     "noise, default", "noise, 3 events", "efficiency, 3 events",
                     "efficiency, 3 events plain"], rows)
    return out + ["", f"Source: `{source}`", ""]


def full_transport_section(d: dict, source: str) -> list[str]:
    """``benchmarks.full_transport``: the 2 % series with the full transport."""
    t2 = d["seconds_to_2pct"]
    fmt = lambda t: "not reached" if t is None else f"{t:.1f} s"  # noqa: E731
    out = ["## The series at 2 % with the full transport (`benchmarks.full_transport`)", "",
           f"The 60-image basis series of the default board at {d['resolution']}² through "
           "the one-pass renderer: today's default transport (2 events, the walk on the "
           "mirror) and the full transport (the walk through the objects) at 3 events, "
           "and at 3 and 4 events with the walk's pass averaged within each class (2 px: "
           "5 × 5, `simulator/rendering/walk_filter.py`; the "
           "key is the 4-event one's), "
           "two seeds per point, in one run. *To 2 %*: the time at which the "
           "worst class's per-pixel noise reaches 2 %, interpolated between measured "
           "points, never extrapolated. *Speed-up*: against the default at matched noise, "
           "the worst class's (below 1: slower).", "",
           f"**Machine:** {machine_words(d['machine'])}; **measured:** {d.get('created', '')}.",
           "", f"Reproduce: `{d.get('command', '')}`", ""]
    rows = []
    for name, pts in d["curves"].items():
        for p in pts:
            rows.append([name, p["spp"], f"{p['series_seconds']['median']:.1f}",
                         " / ".join(f"{v:.2%}" for v in p["noise"].values())])
    out += md_table(["transport", "spp", "seconds (median of 2 seeds)",
                     "noise substrate / silver / gold"], rows) + [""]
    out += md_table(["key", "target", "measured"], [
        ["device_series_128_2pct_seconds (this run)", "≤ 60 s (aim 20 s)",
         fmt(d.get("device_series_128_2pct_seconds"))],
        ["device_series_128_2pct_full_transport_seconds", f"≤ {d['target_seconds']:.0f} s",
         fmt(d.get("device_series_128_2pct_full_transport_seconds"))]]
        + [[f"{name}: worst-class speed-up against the default", "",
            "" if v is None else f"{v:.2f}"]
           for name, v in d["speedup_vs_default_worst_class"].items()]
        + [[f"{name}: to 2 %", "", fmt(t)] for name, t in t2.items()])
    return out + ["", f"Source: `{source}`", ""]


def light_tracer_events_section(d: dict, source: str) -> list[str]:
    """``benchmarks.light_tracer_events``: the full transport against the light tracer."""
    sizes = d.get("sizes", [d.get("resolution")])
    lspp = d.get("light_spp_at_32", d.get("light_spp"))
    cspp = d.get("camera_spp_at_32", d.get("camera_spp"))
    out = ["## The full transport against the light tracer "
           "(`benchmarks.light_tracer_events`)", "",
           f"The default board at {', '.join(f'{r}²' for r in sizes)}, one cap's pattern at a "
           f"time: the light tracer (`ptracer`, spp {lspp} at 32², `mirror_bounces` = k) "
           f"against the camera side's full transport at k events (`device_pattern`, spp "
           f"{cspp} at 32², the walk through the objects, unfiltered); the spp scaled by "
           "(32/res)² at the other sizes, so that each render draws about as many paths. "
           "Beside them the commands' default (the one-pass series: 4 events through the "
           "objects, the walk filtered) and the old default (2 events, the walk on the "
           "mirror), and the light tracer at k against itself at 5 events (the same seeds: "
           "the same paths cut short, its SE the paired difference's). Two seeds each; "
           "per class the relative difference of the class means ± its SE (from the two "
           "seeds of both sides: one degree of freedom each, a rough SE). The board's "
           "normal-mapped BSDFs reach the light tracer through `adjoint` (until "
           "2026-12-24, 13:00 UTC, the light tracer did not render their adjoint: "
           "docs/rendering.md).", "",
           f"**Machine:** {machine_words(d['machine'])}; **measured:** {d.get('created', '')}.",
           "", f"Reproduce: `{d.get('command', '')}`", ""]
    pm = lambda v: "" if v is None else f"{v['rel']:+.2%} ± {v['se']:.2%}"  # noqa: E731
    rows = []
    for r in d["rows"]:
        for c, v in r["full_transport_vs_light_tracer"].items():
            new = "default_vs_light_tracer" if "old_default_vs_light_tracer" in r else None
            old = ("old_default_vs_light_tracer" if new else "default_vs_light_tracer")
            rows.append([r.get("res", d.get("resolution")), r["events"],
                         f"{r['cap']} (θ = {r['theta_deg']}°)", c, pm(v),
                         pm(r[new][c]) if new else "", pm(r[old][c]),
                         pm(r.get("light_tracer_vs_5_events", {}).get(c)) or "—"])
    out += md_table(["size", "events (k)", "cap", "class", "full transport − light tracer",
                     "default − light tracer", "old default − light tracer",
                     "light tracer k − light tracer 5"], rows)
    conv = d.get("events_to_converge")
    if conv:
        out += ["", f"The light tracer's events to converge: the fewest whose every cap is "
                f"within {d['tolerance']:.1%} of 5 events (its worst cap there, the largest "
                "paired SE; — where not even 4 are):", ""]
        classes = list(next(iter(conv.values())))
        cell = lambda v: "—" if v is None else (  # noqa: E731
            f"{v['events']} ({v['worst']:+.2%}, SE ≤ {v['max_se']:.2%})"
            if isinstance(v, dict) else v)
        out += md_table(["size"] + classes, [[f"{res}²"] + [cell(v.get(c)) for c in classes]
                                             for res, v in conv.items()])
    return out + ["", f"Source: `{source}`", ""]


def design_instances_section(d: dict, source: str) -> list[str]:
    """``benchmarks.design_instances``: designs judged on held-out instances."""
    from .design_instances import table
    spread = "spread" in source
    return ["## Designs on instances they never saw (`benchmarks.design_instances`)"
            + (": materials spread from part to part" if spread else ""), "",
            *(["Each part's mean α (and the PCB mask's mean albedo) drawn anew "
               "(`benchmarks.design_instances.SPREADS`, `part_alpha_log_std`, "
               "`part_albedo_rel_std`), besides its layout and texture seeds.", ""]
              if spread else []),
            "Each variant fitted on 4 training instances of the scene (or the first alone: "
            "design/one) and judged on 2 held-out ones: its patterns rendered through the "
            "device on them (device) and their G·p (image space); accuracy ± binomial SE "
            "over the held-out pixels, recall per class in the scene's class order.", "",
            f"**Machine:** {machine_words(d['machine'])}; **measured:** {d.get('created', '')}.",
            "", f"Reproduce: `{d.get('command', '')}`", "", table(d), "",
            f"Source: `{source}`", ""]


def calibration_section(d: dict, source: str) -> list[str]:
    """``benchmarks.calibration``: the device as built recovered from captures."""
    from .calibration import table
    renders = ", ".join(str(t["renders"]) for t in d["trials"])
    seconds = ", ".join(f"{t['seconds']:.0f}" for t in d["trials"])
    return ["## The device calibrated from captures (`benchmarks.calibration`)", "",
            "The shipped calibration target on a device built with the mirror 2 % long, α "
            "0.25 for 0.2, the target 0.3 mm off F and tilted, γ 2.0 for 2.2; per trial new "
            "captures (16-bit levels with shot noise) and ramp, fitted by `catadioptric "
            "calibrate`'s fit. The error of each unknown per trial, the worst, and the SE "
            "the fit reports (its floor).", "",
            f"**Machine:** {machine_words(d['machine'])}; **measured:** {d.get('created', '')}; "
            f"{d['settings']['res']}² px, fit renders at spp {d['settings']['spp']}; "
            f"renders per fit: {renders}; seconds per trial: {seconds}.",
            "", f"Reproduce: `{d.get('command', '')}`", "", table(d), "",
            f"Source: `{source}`", ""]


def seeds_words(st: dict) -> str:
    """How many seeds each side of the transport ladder had."""
    if "seeds" not in st:
        return "two seeds each side"
    per = ", ".join(f"{n} at {r}²" for r, n in (p.split(":") for p in st["seeds"].split(",")))
    return f"the reference and the default rung {per} seeds, every other rung two"


def transport_ladder_section(d: dict, source: str) -> list[str]:
    """``benchmarks.transport_ladder``: the transports per cap against the event-converged
    reference."""
    from .transport_ladder import table
    st = d["settings"]
    return ["## The transport ladder per cap (`benchmarks.transport_ladder`)", "",
            f"Per cap and class against the reference ({d['reference_events']} events, the "
            f"walk through the objects, unfiltered, spp {st['ref_spp']}): every rung at spp "
            f"{st['spp']}; {seeds_words(st)}; beyond: |bias| > max(2 %, 3 SE), the SE from "
            "8 × 8 px tiles and the seeds (`benchmarks/percap.py`); in brackets the caps "
            "an unbiased transport puts beyond by chance (from the SE's degrees of "
            "freedom, where the results have it). *default* marks the rung the scene "
            "file renders; *SE check*: the mean of z² over the caps of that rung's second "
            "half of seeds against its first (1 where the SE is right; above 1 it is "
            "low by the square root).", "",
            f"**Machine:** {machine_words(d['machine'])}; **measured:** {d.get('created', '')}.",
            "", f"Reproduce: `{d.get('command', '')}`", "", table(d), "",
            f"Source: `{source}`", ""]


def seed_sets_section(d: dict, source: str) -> list[str]:
    """``benchmarks.seed_sets``: the scene file's default against the reference, every
    pairing of independent sets of seeds."""
    st = d["settings"]
    lines = [f"## Beyond by chance or by bias: independent seed sets, `{st['scene']}` at "
             f"{st['res']}² (`benchmarks.seed_sets`)", "",
             "The scene file's default ("
             + ", ".join(f"{k} {v}" for k, v in d["transport"].items())
             + f") at spp {st['spp']} against the "
             f"reference ({d['reference_events']} events, the walk through the objects, "
             f"unfiltered, spp {st['ref_spp']}), {st['sets']} sets of {st['seeds']} seeds each "
             "side, every set against every set: per class the caps beyond max(2 %, 3 SE) "
             "(bias ± SE) and, in brackets, how many chance alone puts there.", "",
             f"**Machine:** {machine_words(d['machine'])}; **measured:** {d.get('created', '')}"
             f"; seconds: default {d['seconds']['default']:.0f}, reference "
             f"{d['seconds']['reference']:.0f}.", "", f"Reproduce: `{d.get('command', '')}`", "",
             "| default set | reference set | class | caps beyond (by chance) |",
             "| --- | --- | --- | --- |"]
    for p in d["pairs"]:
        for c, v in p["classes"].items():
            caps = ", ".join(f"{j}: {b:+.1%} ± {e:.1%}" for j, b, e in v["beyond"]) or "none"
            lines.append(f"| {p['default_set']} | {p['reference_set']} | {c} | {caps} "
                         f"({v['expected_beyond']:.1f}) |")
    return lines + ["", f"Source: `{source}`", ""]


def light_tracer_seeds_section(d: dict, source: str) -> list[str]:
    """``benchmarks.light_tracer_seeds``: the default against the light tracer, N seeds a
    side, per cap."""
    tr = d["default"]
    lines = [f"## The default against the light tracer with {d['seeds']} seeds a side, "
             f"{d['res']}² (`benchmarks.light_tracer_seeds`)", "",
             "The commands' default one-pass series ("
             + ", ".join(f"{k} {v}" for k, v in tr.items())
             + f"; spp {d['camera_spp']}) against the light tracer (`ptracer`, "
             f"{d['light_events']} scattering events, spp {d['light_spp']}; the board's "
             f"normal-mapped BSDFs through `adjoint`), {d['seeds']} seeds each side: per "
             "class and cap the bias of the class mean ± its SE over tiles and seeds "
             "(`benchmarks/percap.py`), beyond max(2 %, 3 SE) marked, and how many caps "
             "chance alone puts beyond.", "",
             f"**Machine:** {machine_words(d['machine'])}; **measured:** {d.get('created', '')}"
             f"; seconds: light tracer {d['seconds']['light_tracer']:.0f}, camera side "
             f"{d['seconds']['camera_side']:.0f}.", "", f"Reproduce: `{d.get('command', '')}`",
             "", "| class (pixels) | " + " | ".join(
                 f"cap {r['cap']}" for r in next(iter(d["classes"].values())))
             + " | beyond by chance |",
             "| --- | " + " | ".join("---" for _ in next(iter(d["classes"].values())))
             + " | --- |"]
    for c, rows in d["classes"].items():
        cells = [f"{r['bias']:+.2%} ± {r['se']:.2%}" + (" (beyond)" if r["beyond"] else "")
                 for r in rows]
        lines.append(f"| {c} ({d['pixels'][c]}) | " + " | ".join(cells)
                     + f" | {d['expected_beyond'][c]:.2f} |")
    return lines + ["", f"Source: `{source}`", ""]


SECTIONS = {"render_rates.json": render_rates_section,
            "transport_ladder.json": transport_ladder_section,
            "calibration.json": calibration_section,
            "design_instances.json": design_instances_section,
            "design_instances_spread.json": design_instances_section,
            "transport_events.json": transport_events_section,
            "full_transport.json": full_transport_section,
            "light_tracer_events.json": light_tracer_events_section}


def page(results: str = RESULTS) -> str:
    files = sorted(glob.glob(os.path.join(results, "*.json"))) + sorted(
        glob.glob(os.path.join(results, "recorded", "*.json")))
    lines = ["# Benchmarks", "",
             "Written by `python -m benchmarks.docs` from the JSON under "
             "`benchmarks/results/`; do not edit by hand. Every number below is a "
             "measurement on the machine its section names; timings on another CPU differ "
             "(AVX-512 or not changes Dr.Jit's kernels by ≈ 1.5×), ratios measured in one "
             "run less so. `make bench` re-runs the benchmarks into `out/bench/`.", ""]
    for f in files:
        with open(f, encoding="utf-8") as fh:
            d = json.load(fh)
        source = os.path.relpath(f, ROOT)
        name = os.path.basename(f)
        prefixed = (seed_sets_section if name.startswith("seed_sets_") else
                    light_tracer_seeds_section if name.startswith("light_tracer_seeds_")
                    else None)
        fn = (SECTIONS.get(name) or prefixed) if os.path.dirname(f) == results else None
        lines += (fn or recorded_section)(d, source)
    return "\n".join(lines).rstrip() + "\n"


def main(argv=None) -> int:
    from catadioptric.simulator.files.io import atomic_path
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--results", default=RESULTS)
    p.add_argument("--out", default=PAGE)
    a = p.parse_args(argv)
    text = page(a.results)
    with atomic_path(a.out, suffix=".md") as tmp:
        with open(tmp, "w", encoding="utf-8") as f:
            f.write(text)
    print(f"wrote {a.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
