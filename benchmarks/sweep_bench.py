"""A 16-point sweep on 2 Ray workers against the same points run one after another in one
process, measured in one run (``make bench``): the ratio of the two times, and the workers'
start-up overhead (Ray's start, the first point's extra time: process start, imports,
kernel compilation in a fresh per-worker cache). Writes ``OUT/sweep_bench.json``.
On a machine with GPUs, ``--gpus-per-point 1 --workers <number of GPUs>`` gives each point one
GPU (Ray sets ``CUDA_VISIBLE_DEVICES``; the CUDA variant is picked where a GPU is visible) —
untested here, no GPU was available."""
from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time

from catadioptric.sweep import load_sweep, run_sweep
from catadioptric.simulator.files.io import write_json

SWEEP = """[sweep]
name = "bench: 16 points"
objectives = ["field_homogeneity", "power_on_object", "parallax_deg"]
[grid]
"optics.mirror_alpha" = [0.1, 0.15, 0.2, 0.3]
"device.focal_length_mm" = [35.0, 50.0, 60.0, 75.0]
[objective_settings]
spp = 32
field_resolution = 48
"""


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--out", default="out/bench")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--gpus-per-point", type=float, default=0.0)
    a = p.parse_args(argv)
    os.makedirs(a.out, exist_ok=True)
    tmp = tempfile.mkdtemp()
    try:
        f = os.path.join(tmp, "sweep.toml")
        with open(f, "w") as fh:
            fh.write(SWEEP.replace("[grid]", f"gpus_per_point = {a.gpus_per_point}\n[grid]"))
        spec = load_sweep(f)
        t0 = time.perf_counter()
        serial = run_sweep(spec, os.path.join(tmp, "serial"), serial=True, progress=False)
        t_serial = time.perf_counter() - t0
        t0 = time.perf_counter()
        ray = run_sweep(spec, os.path.join(tmp, "ray"), workers=a.workers, progress=False)
        t_ray = time.perf_counter() - t0
        same = all(r1.get(o) == r2.get(o) for r1, r2 in zip(serial["rows"], ray["rows"])
                   for o in spec["objectives"])
        per_point_serial = sorted(r["seconds"] for r in serial["rows"])
        per_point_ray = sorted(r["seconds"] for r in ray["rows"])
        result = {"points": len(serial["rows"]), "workers": a.workers,
                  "serial_seconds": t_serial, "ray_seconds": t_ray,
                  "speedup": t_serial / t_ray, "identical_objectives": same,
                  "ray_start_seconds": ray.get("ray_start_seconds"),
                  "first_point_extra_seconds": max(per_point_ray) - sorted(per_point_ray)[len(per_point_ray) // 2],
                  "median_point_seconds": {"serial": per_point_serial[len(per_point_serial) // 2],
                                           "ray": per_point_ray[len(per_point_ray) // 2]}}
        write_json(os.path.join(a.out, "sweep_bench.json"), result)
        print(result, file=sys.stderr)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
