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


SECTIONS = {"render_rates.json": render_rates_section}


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
        fn = SECTIONS.get(os.path.basename(f)) if os.path.dirname(f) == results else None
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
