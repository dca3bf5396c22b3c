"""The device rung's series with the full transport at 2 % noise, against today's default,
in one run: ``python -m benchmarks.full_transport --out out/bench``.

The 60-image basis series of the default board on the default device at 128² (``--res``),
rendered by the one-pass renderer in two transports, each at the spp around its 2 % point
with two seeds per point (``benchmarks.run.curve_point``: the median time of the seeds'
renders, after a compile at spp 4):

- ``default``: what the commands render today: 2 scattering events, the walk on the
  mirror only (its vertices at spp/4, ``walk_rate = 4``);
- ``full, 3 events``: the walk through the objects
  (``object_interreflection = true``) sampled as the renderer samples it (the object
  branch, the split directions, the merged vertices:
  :func:`catadioptric.simulator.rendering.integrators.device_field.scatter_chain`), its
  vertices at spp/4;
- ``full, 3 events, walk filtered 2 px`` and :data:`FULL` (4 events): the same with the
  walk's pass averaged within each class over 5 × 5 px
  (:mod:`catadioptric.simulator.rendering.walk_filter`, r = 2 px): the per-pixel noise of
  the filtered images (their neighbours correlated), the class means per cap kept (the
  bias: ``benchmarks.transport_ladder``).

Per curve: the time at which its worst class reaches 2 % per-pixel noise
(:func:`benchmarks.run.time_to_worst`, interpolated between measured points, never
extrapolated): ``device_series_128_2pct_seconds`` for the default (measured in this run
again, so that the ratio is one run's) and ``device_series_128_2pct_full_transport_seconds``
for :data:`FULL`; and per class, the full transport's speed-up against
the default at matched noise (below 1: slower), the worst of them headlined. What each
transport leaves out per cap is ``benchmarks.transport_events``' part. Writes
``OUT/full_transport.json``.
"""
from __future__ import annotations

import argparse
import os
import sys
import time

from .run import curve_point, matched_speedup, time_to_worst

TARGET = 0.02
#: the target of ``device_series_128_2pct_full_transport_seconds`` on 2 cores [s]
TARGET_SECONDS = 30.0


#: the transport whose time is ``device_series_128_2pct_full_transport_seconds``: the
#: events that carry more than the noise on every cap of the default board (4: 3 leaves
#: 1–3 of silver's caps beyond max(2 %, 3 SE) of 5; docs/device-rung.md), the object's
#: own light, the walk's pass filtered (``walk_filter``)
FULL = "full, 4 events, walk filtered 2 px"


def transports(quick: bool, labels=None) -> dict:
    """name → (one-pass options, spp of the curve: around where it reaches 2 %)."""
    full = {"object_interreflection": True}
    filt = {**full, "walk_filter": 2, "labels": labels}
    return {"default": ({"mirror_scatters": 2},
                        (4, 8) if quick else (128, 256, 512, 1024)),
            "full, 3 events": ({**full, "mirror_scatters": 3},
                               (4, 8) if quick else (512, 1024, 2048)),
            "full, 3 events, walk filtered 2 px": ({**filt, "mirror_scatters": 3},
                                                   (4, 8) if quick else (256, 512, 1024)),
            FULL: ({**filt, "mirror_scatters": 4}, (4, 8) if quick else (256, 512, 1024))}


def point(label, make, labels, seeds=(1, 2)) -> dict:
    """A curve's point (:func:`benchmarks.run.curve_point`), compiled by a render at spp 4
    first: the kernels take the sizes as opaque values, so that one compile serves every
    spp, and the warm-up need not be a full render."""
    make(99, 4)()
    return curve_point(label, lambda seed: make(seed, None), labels, seeds=seeds,
                       compiled=True)


def main(argv=None) -> int:
    from catadioptric.scenes.pcb import LABELS, PCB
    from catadioptric.simulator.files.io import write_json
    from catadioptric.simulator.optics.geometry import DeviceGeometry
    from catadioptric.simulator.optics.patterns import BasisPatterns
    from catadioptric.simulator.rendering.render import OnePassRenderer
    from catadioptric.simulator.rendering.scene import DeviceScene

    from .render_rates import machine
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/bench")
    ap.add_argument("--res", type=int, default=128)
    ap.add_argument("--quick", action="store_true", help="24², few samples")
    a = ap.parse_args(argv)
    log = lambda *m: print(*m, file=sys.stderr, flush=True)  # noqa: E731
    res = 24 if a.quick else a.res
    g = DeviceGeometry()
    basis = BasisPatterns.regular(g)
    pcb = PCB()
    scene = DeviceScene(pcb.mitsuba_shapes(), basis, geometry=g, resolution=res)
    labels = scene.pixel_labels(pcb.shape_labels())
    curves = {}
    for name, (options, counts) in transports(a.quick, labels).items():
        curves[name] = []
        for spp in counts:
            p = point(f"{name} spp {spp}", lambda seed, n, spp=spp, o=options: (
                lambda: OnePassRenderer(scene, spp=n or spp, seed=seed, **o).render_basis()),
                labels)
            p["spp"] = spp
            curves[name].append(p)
            log(p["config"], round(p["series_seconds"]["median"], 1), "s",
                {k: round(v, 4) for k, v in p["noise"].items()})
            if max(p["noise"].values()) <= TARGET * 0.85:
                break  # the 2 % point is bracketed
    t2 = {name: time_to_worst(pts, TARGET) for name, pts in curves.items()}
    speedup = {name: {cls: matched_speedup(curves[name], curves["default"], cls)
                      for cls in LABELS} for name in curves if name != "default"}
    worst = {name: min((v["worst"] for v in s.values() if v), default=None)
             for name, s in speedup.items()}
    key = t2[FULL] if res == 128 else None
    # the 4-event transport's cost at equal spp is benchmarks.transport_events' part
    result = {"machine": machine(), "created": time.strftime("%Y-%m-%d"),
              "command": "python -m benchmarks.full_transport --out out/bench",
              "resolution": res, "m": basis.m, "target_noise": TARGET, "curves": curves,
              "seconds_to_2pct": t2,
              # per class: the speed-up of each full transport against the default at
              # matched noise (below 1: slower), at the ends and the middle of the range
              # both curves cover
              "speedup_vs_default": speedup, "speedup_vs_default_worst_class": worst,
              "device_series_128_2pct_seconds": t2["default"] if res == 128 else None,
              "device_series_128_2pct_full_transport_seconds": key,
              "target_seconds": TARGET_SECONDS,
              "within_target": None if key is None else key <= TARGET_SECONDS}
    os.makedirs(a.out, exist_ok=True)
    write_json(os.path.join(a.out, "full_transport.json"), result)
    log("seconds to 2 %:", t2, "worst-class speed-up against the default:", worst)
    return 0


if __name__ == "__main__":
    sys.exit(main())
