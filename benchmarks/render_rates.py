"""The rates behind the size estimate (:func:`catadioptric.pipeline.settings.estimate`),
measured on this machine: ``python -m benchmarks.render_rates --out out/bench``.

``catadioptric render`` is run as a user runs it (a new process: imports, scene, kernels
and the render, wall clock) on every shipped scene (``scenes/pcb.toml`` and
``scenes/suite/*.toml``), at three sizes each, for the four kinds of render the estimate
tells apart: a basis series in one pass on the device (the rung ``auto`` picks for every
shipped scene) and on the distant rung, and patterns rendered one by one (``--method
per-pattern``) on both. Per kind, the model

    t = t₀ + work / rate,   work = pixels · spp · images (· emitter samples, per pattern)

is fitted by least squares on the two smaller sizes of every scene; the largest size of
each is held out and its estimate compared with the measured time (the ratio, which the
issue bounds by 2×). Writes ``OUT/render_rates.json`` (every point, the fit, the held-out
ratios, the machine); ``--install`` also writes the fitted rates to
``catadioptric/pipeline/data/render_rates.json``, the table the estimate reads.
"""
from __future__ import annotations

import argparse
import glob
import os
import platform
import subprocess
import sys
import tempfile
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TABLE = os.path.join(ROOT, "catadioptric", "pipeline", "data", "render_rates.json")

#: (res, spp): two to fit, the last held out
SIZES_ONE_PASS = [(32, 32), (96, 64), (128, 128)]
SIZES_PER_PATTERN = [(32, 16), (64, 32), (96, 64)]
PER_PATTERN_IMAGES = 6


def machine() -> dict:
    """The CPU (model name, AVX-512 or not), cores and Python, as every timing names them."""
    model, flags = platform.processor() or "unknown", ""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith("model name") and model in ("unknown", "x86_64", ""):
                    model = line.split(":", 1)[1].strip()
                if line.startswith("flags"):
                    flags = line
                    break
    except OSError:
        pass
    return {"cpu": model, "avx512": " avx512f" in flags, "cores": os.cpu_count(),
            "python": platform.python_version()}


def scenes() -> list[str]:
    return [os.path.join(ROOT, "scenes", "pcb.toml")] + sorted(
        glob.glob(os.path.join(ROOT, "scenes", "suite", "*.toml")))


def timed_render(args: list[str], folder: str) -> float:
    """Wall-clock seconds of ``catadioptric render ARGS`` in a new process."""
    out = os.path.join(folder, "r.exr")
    if os.path.exists(out):
        os.remove(out)
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "catadioptric.cli", "render", *args, "--out",
                        out, "--quiet", "--seed", "1"], capture_output=True, text=True)
    t = time.perf_counter() - t0
    if r.returncode:
        raise SystemExit(f"render {' '.join(args)} failed: {r.stderr.strip()[-800:]}")
    return t


def scene_facts(path: str) -> dict:
    """The basis size and emitter samples of a scene file (the estimate's inputs)."""
    from catadioptric.pipeline.settings import load_scene_config
    cfg = load_scene_config(path)
    return {"m": cfg.basis.m, "emitter_samples": cfg.render.emitter_samples}


def points(quick: bool = False) -> list[dict]:
    """Every measured render: kind, scene, res, spp, images, work, seconds."""
    rows = []
    with tempfile.TemporaryDirectory() as folder:
        for scene in scenes():
            facts = scene_facts(scene)
            name = os.path.relpath(scene, ROOT)
            kinds = [("one_pass_device", ["--rung", "device"], SIZES_ONE_PASS)]
            if name == "scenes/pcb.toml":  # the distant rung and per pattern: one scene
                kinds += [("one_pass_distant", ["--rung", "distant"], SIZES_ONE_PASS),
                          ("per_pattern_device", ["--rung", "device"], SIZES_PER_PATTERN),
                          ("per_pattern_distant", ["--rung", "distant"], SIZES_PER_PATTERN)]
            for kind, rung, sizes in kinds:
                per = kind.startswith("per_pattern")
                images = PER_PATTERN_IMAGES if per else facts["m"]
                for k, (res, spp) in enumerate(sizes[:2] if quick else sizes):
                    args = ["--scene", scene, *rung, "--res", str(res), "--spp", str(spp),
                            "--patterns", f"basis:{images}" if per else f"basis:{facts['m']}"]
                    if per:
                        args += ["--method", "per-pattern"]
                    work = res * res * spp * images * (facts["emitter_samples"] if per else 1)
                    t = timed_render(args, folder)
                    rows.append({"kind": kind, "scene": name, "res": res, "spp": spp,
                                 "images": images, "work": work, "seconds": round(t, 3),
                                 "held_out": k == len(sizes) - 1})
                    print(f"{kind:20s} {name:36s} {res:4d}² spp {spp:3d}: {t:6.1f} s",
                          file=sys.stderr, flush=True)
    return rows


def fit(rows: list[dict]) -> dict:
    """Per kind: t₀ [s] and rate [work/s] by least squares on the points not held out."""
    out = {}
    for kind in sorted({r["kind"] for r in rows}):
        use = [r for r in rows if r["kind"] == kind and not r["held_out"]]
        A = np.array([[1.0, r["work"]] for r in use])
        t = np.array([r["seconds"] for r in use])
        (t0, inv_rate), *_ = np.linalg.lstsq(A, t, rcond=None)
        t0 = max(float(t0), 0.0)
        inv_rate = max(float(inv_rate), 1e-12)
        out[kind] = {"t0_s": round(t0, 2), "rate_per_s": float(f"{1.0 / inv_rate:.3g}")}
    return out


def held_out(rows: list[dict], rates: dict) -> list[dict]:
    """Estimate / measured at every held-out point."""
    res = []
    for r in rows:
        if r["held_out"]:
            k = rates[r["kind"]]
            est = k["t0_s"] + r["work"] / k["rate_per_s"]
            res.append({**{x: r[x] for x in ("kind", "scene", "res", "spp", "images")},
                        "measured_s": r["seconds"], "estimated_s": round(est, 2),
                        "ratio": round(est / r["seconds"], 3)})
    return res


def main(argv=None) -> int:
    from catadioptric.simulator.files.io import write_json
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", default="out/bench")
    p.add_argument("--install", action="store_true",
                   help="also write the fitted rates to the table the estimate reads")
    a = p.parse_args(argv)
    os.makedirs(a.out, exist_ok=True)
    rows = points()
    rates = fit(rows)
    check = held_out(rows, rates)
    worst = max(check, key=lambda c: max(c["ratio"], 1 / c["ratio"]))
    result = {"machine": machine(), "created": time.strftime("%Y-%m-%d"),
              "command": "python -m benchmarks.render_rates --out out/bench --install",
              "model": "t = t0 + work / rate; work = pixels · spp · images "
                       "(· emitter samples per pattern); fitted per kind on two sizes of "
                       "every scene, the third held out",
              "rates": rates, "held_out": check,
              "worst_ratio": worst["ratio"], "points": rows}
    write_json(os.path.join(a.out, "render_rates.json"), result)
    for c in check:
        print(f"held out {c['kind']:20s} {c['scene']:36s}: estimated {c['estimated_s']:6.1f} s,"
              f" measured {c['measured_s']:6.1f} s, ratio {c['ratio']:.2f}", file=sys.stderr)
    print(f"worst held-out ratio {worst['ratio']:.2f} ({worst['kind']}, {worst['scene']})",
          file=sys.stderr)
    if a.install:
        write_json(TABLE, {k: result[k] for k in ("machine", "created", "command", "model",
                                                  "rates", "held_out", "worst_ratio")})
        print(f"wrote {os.path.relpath(TABLE, ROOT)}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
