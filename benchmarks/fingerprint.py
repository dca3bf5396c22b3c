"""Fingerprint of what the default scene renders and computes: run before and after a
refactor that must change no behaviour (``python -m benchmarks.fingerprint --out DIR``).

Renders, through the CLI only (so that any version of the code runs it), the basis series
of the default scene on the distant and the device rung, a per-pattern render, and a small
demo; prints one SHA-256 per image array (pixels only: the files' metadata carries versions
and times) and the demo's numbers (its summary without timings). Two runs of the same code
print the same lines, except the light tracer's (atomic splatting), which is not rendered
here.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys

import numpy as np
import OpenEXR

RUNS = {
    # the rungs named: the default (auto) is the device for this board since 9e278ff
    "series_distant": ["render", "--rung", "distant", "--res", "48", "--spp", "32", "--seed",
                       "3", "--quiet"],
    "series_device": ["render", "--rung", "device", "--res", "24", "--spp", "16",
                      "--patterns", "basis:12", "--delta", "25", "--seed", "3", "--quiet"],
    "uniform_per_pattern": ["render", "--rung", "distant", "--patterns", "uniform", "--res",
                            "32", "--spp", "16", "--seed", "3", "--quiet"],
}
DEMO = ["demo", "--res", "32", "--spp", "16", "--optical-spp", "64", "--series-spp", "128",
        "--m", "30", "--delta", "20", "--rung", "distant", "--quiet"]


def _cli(args):
    r = subprocess.run([sys.executable, "-m", "catadioptric.cli", *args], capture_output=True,
                       text=True)
    if r.returncode:
        raise SystemExit(f"{' '.join(args)} failed: {r.stderr.strip()[-500:]}")


def exr_hash(path: str) -> str:
    """SHA-256 over the channels' pixel arrays, in name order."""
    with OpenEXR.File(path) as f:
        ch = f.channels()
        h = hashlib.sha256()
        for name in sorted(ch):
            h.update(name.encode())
            h.update(np.ascontiguousarray(ch[name].pixels).tobytes())
    return h.hexdigest()


def _strip(d):
    if isinstance(d, dict):
        return {k: _strip(v) for k, v in d.items()
                if "timing" not in k and k not in ("versions", "command", "created", "seconds")}
    if isinstance(d, list):
        return [_strip(v) for v in d]
    return d


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True)
    a = ap.parse_args(argv)
    os.makedirs(a.out, exist_ok=True)
    for name, args in RUNS.items():
        path = os.path.join(a.out, f"{name}.exr")
        if os.path.exists(path):
            os.remove(path)
        _cli([*args, "--out", path])
        print(f"{name} {exr_hash(path)}")
    demo = os.path.join(a.out, "demo")
    _cli([*DEMO, "--out", demo])
    with open(os.path.join(demo, "summary.json")) as f:
        s = _strip(json.load(f))
    for key in ("optical_vs_digital", "accuracy", "recall"):
        if key in s:
            print(f"demo.{key} {json.dumps(s[key], sort_keys=True)}")
    with np.load(os.path.join(demo, "series.npz")) as z:
        for k in sorted(z.files):
            print(f"demo.series.{k} {hashlib.sha256(np.ascontiguousarray(z[k]).tobytes()).hexdigest()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
