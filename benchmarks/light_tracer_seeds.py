"""The commands' default series against the light tracer per cap, with N seeds a side:
``python -m benchmarks.light_tracer_seeds --out out/bench --res 48 --caps 50,51,58``.

``benchmarks.light_tracer_events`` holds every event count and size with two seeds each (a
rough, one-degree-of-freedom SE); this one takes a few caps at one size and renders them
with ``--seeds`` seeds on each side: the light tracer (``ptracer`` at 5 scattering events
after the lens, spp ``--light-spp``, seeds 201…) and the default one-pass series
(``[render]`` of :class:`~catadioptric.pipeline.settings.RenderSettings`: 4 events through
the objects, the walk's pass filtered; spp ``--camera-spp``, seeds 301…). Per class and cap
the bias of the class mean with its SE over tiles and seeds (:func:`benchmarks.percap.bias`,
(N − 1) degrees of freedom per tile) and whether it is beyond max(2 %, 3 SE).

Writes ``OUT/light_tracer_seeds_<res>.json``.
"""
from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from .light_tracer_events import EVENTS
from .percap import bias

#: scattering events of the light tracer after the lens: light_tracer_events' converged reference
LIGHT_EVENTS = EVENTS[-1]


def main(argv=None) -> int:
    from catadioptric.pipeline.renderers import device_transport
    from catadioptric.pipeline.settings import RenderSettings
    from catadioptric.scenes.pcb import LABELS, PCB
    from catadioptric.simulator.files.io import write_json
    from catadioptric.simulator.optics.device import DeviceOptics
    from catadioptric.simulator.optics.geometry import DeviceGeometry
    from catadioptric.simulator.optics.patterns import BasisPatterns, basis_series
    from catadioptric.simulator.rendering.render import OnePassRenderer, Renderer
    from catadioptric.simulator.rendering.scene import DeviceScene

    from .render_rates import machine
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/bench")
    ap.add_argument("--res", type=int, default=32)
    ap.add_argument("--caps", default="27,35,45", help="comma-separated cap indices")
    ap.add_argument("--seeds", type=int, default=8, help="seeds on each side (≥ 2)")
    ap.add_argument("--light-spp", type=int, default=16384)
    ap.add_argument("--camera-spp", type=int, default=1024)
    a = ap.parse_args(argv)
    if a.seeds < 2:
        ap.error("--seeds must be at least 2")
    try:
        caps = [int(c) for c in a.caps.split(",")]
    except ValueError:
        ap.error(f"--caps must be comma-separated integers, got {a.caps!r}")
    log = lambda *m: print(*m, file=sys.stderr, flush=True)  # noqa: E731
    s = RenderSettings()
    g = DeviceGeometry()
    basis = BasisPatterns.regular(g)
    if not all(0 <= c < basis.m for c in caps):
        ap.error(f"--caps must be in [0, {basis.m})")
    pcb = PCB()
    scene = DeviceScene(pcb.mitsuba_shapes(), basis, geometry=g, resolution=a.res,
                        optics=DeviceOptics(mirror_bounces=LIGHT_EVENTS))
    labels = scene.pixel_labels(pcb.shape_labels())
    patterns = [basis_series(basis)[j] for j in caps]
    t0 = time.perf_counter()
    light = np.array([Renderer(scene, spp=a.light_spp, seed=201 + i).render(patterns)
                      for i in range(a.seeds)])
    t_light = time.perf_counter() - t0
    opts = device_transport(s, labels)
    t0 = time.perf_counter()
    camera = np.array([OnePassRenderer(scene, spp=a.camera_spp, seed=301 + i, **opts)
                       .render_basis()[caps] for i in range(a.seeds)])
    t_camera = time.perf_counter() - t0
    per = bias(camera, light, labels, list(LABELS), x_filter_px=opts.get("walk_filter", 0))
    rows = {c: [{"cap": j, "bias": round(float(b), 5), "se": round(float(e), 5),
                 "beyond": i in v["caps_beyond"]}
                for i, (j, b, e) in enumerate(zip(caps, v["bias"], v["se"]))]
            for c, v in per.items()}
    for c, r in rows.items():
        log(f"{a.res}² {c}: " + ", ".join(f"cap {x['cap']} {x['bias']:+.2%} ± {x['se']:.2%}"
                                         + (" (beyond)" if x["beyond"] else "") for x in r))
    result = {"machine": machine(), "created": time.strftime("%Y-%m-%d"),
              "command": ("python -m benchmarks.light_tracer_seeds --out out/bench "
                          f"--res {a.res} --caps {a.caps} --seeds {a.seeds}"),
              "res": a.res, "seeds": a.seeds, "light_spp": a.light_spp,
              "camera_spp": a.camera_spp, "light_events": LIGHT_EVENTS,
              "default": {"mirror_scatters": s.mirror_scatters,
                          "object_interreflection": s.object_interreflection,
                          "walk_filter_px": opts.get("walk_filter", 0)},
              "seconds": {"light_tracer": round(t_light, 1), "camera_side": round(t_camera, 1)},
              "pixels": {c: int((labels == k).sum()) for k, c in enumerate(LABELS)},
              "dof": {c: v["dof"] for c, v in per.items()},
              "expected_beyond": {c: v["expected_beyond"] for c, v in per.items()},
              "classes": rows}
    write_json(f"{a.out}/light_tracer_seeds_{a.res}.json", result)
    log(f"light tracer {t_light:.0f} s, camera side {t_camera:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
