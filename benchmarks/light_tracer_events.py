"""The full transport against the light tracer on the default board, per class and cap, at
3, 4 and 5 scattering events: ``python -m benchmarks.light_tracer_events --out out/bench``.

The light tracer (``ptracer``: projector → ideal lens → rough mirror → object → camera,
``[optics] mirror_bounces`` = k events after the lens) shares no code with the camera-side
renderers. Per event count k and per cap of ``CAPS`` (an inner-, a middle- and an
outer-ring cap: where the commands' default misses silver most), it renders the cap's
pattern with two seeds, and so does the camera side with the full transport (``device_pattern``:
the walk through the objects at k events, sampled as the renderer samples it), both on
the default board at 32². Per class: the relative difference of the two class means, with
its SE from the two seeds of both sides (one degree of freedom each: a rough SE), and the
commands' default (2 events, the walk on the mirror) beside them. Writes
``OUT/light_tracer_events.json``.
"""
from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

CAPS = (5, 35, 58)
EVENTS = (3, 4, 5)


def class_means(scene, labels, classes, make, pattern, seeds=(1, 2)):
    """Per class: the class means of each seed's render of ``pattern`` (seeds,)."""
    keep = [(k, c) for k, c in enumerate(classes) if (labels == k).sum() >= 20]
    out = {c: [] for _, c in keep}
    for s in seeds:
        img = make(s).render_one(pattern)
        for k, c in keep:
            out[c].append(float(img[labels == k].mean()))
    return {c: np.array(v) for c, v in out.items()}


def compare(a, b) -> dict:
    """b against a: relative difference and its SE (two seeds each)."""
    ma, mb = a.mean(), b.mean()
    se = np.sqrt(((a[0] - a[1]) ** 2 + (b[0] - b[1]) ** 2) / 4) / ma
    return {"rel": round(float(mb / ma - 1), 5), "se": round(float(se), 5)}


def main(argv=None) -> int:
    from catadioptric.scenes.pcb import LABELS, PCB
    from catadioptric.simulator.files.io import write_json
    from catadioptric.simulator.optics.device import DeviceOptics
    from catadioptric.simulator.optics.geometry import DeviceGeometry
    from catadioptric.simulator.optics.patterns import BasisPatterns, basis_series
    from catadioptric.simulator.rendering.render import Renderer
    from catadioptric.simulator.rendering.scene import DeviceScene

    from .render_rates import machine
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/bench")
    ap.add_argument("--res", type=int, default=32)
    ap.add_argument("--light-spp", type=int, default=8192)
    ap.add_argument("--camera-spp", type=int, default=512)
    ap.add_argument("--quick", action="store_true", help="12², few samples, one cap")
    a = ap.parse_args(argv)
    log = lambda *m: print(*m, file=sys.stderr, flush=True)  # noqa: E731
    res, lspp, cspp = (12, 256, 32) if a.quick else (a.res, a.light_spp, a.camera_spp)
    caps = CAPS[:1] if a.quick else CAPS
    g = DeviceGeometry()
    basis = BasisPatterns.regular(g)
    patterns = basis_series(basis)
    pcb = PCB()
    rows = []
    for k in EVENTS:
        scene = DeviceScene(pcb.mitsuba_shapes(), basis, geometry=g,
                            optics=DeviceOptics(mirror_bounces=k), resolution=res)
        labels = scene.pixel_labels(pcb.shape_labels())
        for j in caps:
            t0 = time.perf_counter()
            light = class_means(scene, labels, LABELS,
                                lambda s: Renderer(scene, spp=lspp, seed=s), patterns[j])
            t_light = time.perf_counter() - t0
            t0 = time.perf_counter()
            full = class_means(scene, labels, LABELS, lambda s: Renderer(
                scene, spp=cspp, seed=s, method="camera_side", mirror_scatters=k,
                object_interreflection=True), patterns[j])
            t_cam = time.perf_counter() - t0
            default = class_means(scene, labels, LABELS, lambda s: Renderer(
                scene, spp=cspp, seed=s, method="camera_side", mirror_scatters=2),
                patterns[j])
            row = {"events": k, "cap": j, "theta_deg": round(float(np.degrees(basis.theta[j])), 1),
                   "seconds": {"light_tracer": round(t_light, 1),
                               "camera_side": round(t_cam, 1)},
                   "full_transport_vs_light_tracer": {c: compare(light[c], full[c])
                                                      for c in light},
                   "default_vs_light_tracer": {c: compare(light[c], default[c])
                                               for c in light}}
            rows.append(row)
            log(f"{k} events, cap {j}:", {c: f"{v['rel']:+.2%} ± {v['se']:.2%}" for c, v in
                                          row["full_transport_vs_light_tracer"].items()},
                "default:", {c: f"{v['rel']:+.2%}" for c, v in
                             row["default_vs_light_tracer"].items()})
    os.makedirs(a.out, exist_ok=True)
    write_json(os.path.join(a.out, "light_tracer_events.json"), {
        "machine": machine(), "created": time.strftime("%Y-%m-%d"),
        "command": "python -m benchmarks.light_tracer_events --out out/bench",
        "resolution": res, "light_spp": lspp, "camera_spp": cspp, "rows": rows})
    return 0


if __name__ == "__main__":
    sys.exit(main())
