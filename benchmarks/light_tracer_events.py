"""The full transport against the light tracer on the default board, per class and cap, at
3, 4 and 5 scattering events and at 32², 48² and 96²:
``python -m benchmarks.light_tracer_events --out out/bench`` (``--sizes 32,48,96``).

The light tracer (``ptracer``: projector → ideal lens → rough mirror → object → camera,
``[optics] mirror_bounces`` = k events after the lens) shares no code with the camera-side
renderers. Per size, per event count k and per cap of ``CAPS`` (an inner-, a middle- and an
outer-ring cap: where the old default missed silver most), it renders the cap's pattern
with two seeds, and so does the camera side with the full transport at k events
(``device_pattern``: the walk through the objects, sampled as the renderer samples it,
unfiltered). Beside them, from the one-pass basis series with two seeds: the commands'
default (``[render]`` of :class:`~catadioptric.pipeline.settings.RenderSettings`: 4
events through the objects, the walk's pass filtered) and the old default (2 events, the
walk on the mirror), each against the light tracer at k.

Per class: the relative difference of the two class means, with its SE from the two seeds
of both sides (one degree of freedom each: a rough SE). The light tracer's own convergence
in events: its k-event class means against its 5-event ones (the same seeds, so the same
paths cut short: the SE is the paired difference's), and per size and class the fewest
events whose every cap is within 0.5 % of 5 events.

Sample counts are per pixel at 32² (``--light-spp``, ``--camera-spp``) and scaled by
(32/res)² at the other sizes (to a power of 2), so that every size's render draws the same number of paths
and a class mean's noise is about the same at every size (not its per-pixel noise).
Writes ``OUT/light_tracer_events.json`` (after every size).
"""
from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

CAPS = (5, 35, 58)
EVENTS = (3, 4, 5)
#: the light tracer's own convergence: within TOLERANCE of 5 events on every cap
TOLERANCE = 0.005


def class_means(labels, classes, images) -> dict:
    """Per class with ≥ 20 pixels: the class means of each seed's image (seeds,)."""
    return {c: np.array([float(img[labels == k].mean()) for img in images])
            for k, c in enumerate(classes) if (labels == k).sum() >= 20}


def compare(a, b) -> dict:
    """b against a: relative difference and its SE (two seeds each)."""
    ma, mb = a.mean(), b.mean()
    se = np.sqrt(((a[0] - a[1]) ** 2 + (b[0] - b[1]) ** 2) / 4) / ma
    return {"rel": round(float(mb / ma - 1), 5), "se": round(float(se), 5)}


def compare_paired(a, b) -> dict:
    """b against a where seed s of b shares its paths with seed s of a (the light tracer at
    fewer events: the same paths cut short): relative difference and the SE of the paired
    difference (two seeds: one degree of freedom)."""
    d = b - a
    return {"rel": round(float(d.mean() / a.mean()), 5),
            "se": round(float(abs(d[0] - d[1]) / 2 / a.mean()), 5)}


def scaled(spp: int, res: int) -> int:
    """spp per pixel at res² drawing about as many paths as ``spp`` at 32²: the power of 2
    nearest spp·(32/res)² (the sampler's sample counts), at least 16."""
    return max(16, 2 ** int(round(np.log2(spp * (32 / res) ** 2))))


def events_to_converge(rows, res: int, classes) -> dict:
    """Per class: the fewest light-tracer events whose every cap is within TOLERANCE of 5
    events at res² (None where not even 4 are), and the largest SE of those differences
    (the paired SE: small, since fewer events are the same paths cut short)."""
    out = {}
    for c in classes:
        for k in EVENTS[:-1]:
            vs = [r["light_tracer_vs_5_events"][c] for r in rows
                  if r["res"] == res and r["events"] == k and c in r["light_tracer_vs_5_events"]]
            if vs and all(abs(v["rel"]) <= TOLERANCE for v in vs):
                out[c] = {"events": k, "worst": max((v["rel"] for v in vs), key=abs),
                          "max_se": max(v["se"] for v in vs)}
                break
        else:
            out[c] = None
    return out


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
    ap.add_argument("--sizes", default="32,48,96")
    ap.add_argument("--light-spp", type=int, default=8192, help="light paths per pixel at 32²")
    ap.add_argument("--camera-spp", type=int, default=512, help="camera samples per pixel at 32²")
    ap.add_argument("--quick", action="store_true", help="12², few samples, one cap")
    a = ap.parse_args(argv)
    log = lambda *m: print(*m, file=sys.stderr, flush=True)  # noqa: E731
    sizes = [12] if a.quick else [int(v) for v in a.sizes.split(",")]
    lspp0, cspp0 = (256, 32) if a.quick else (a.light_spp, a.camera_spp)
    caps = CAPS[:1] if a.quick else CAPS
    seeds = (1, 2)
    s = RenderSettings()
    default = {"mirror_scatters": s.mirror_scatters,
               "object_interreflection": s.object_interreflection}
    g = DeviceGeometry()
    basis = BasisPatterns.regular(g)
    patterns = basis_series(basis)
    pcb = PCB()
    result = {"machine": machine(), "created": time.strftime("%Y-%m-%d"),
              "command": "python -m benchmarks.light_tracer_events --out out/bench",
              "sizes": sizes, "light_spp_at_32": lspp0, "camera_spp_at_32": cspp0,
              "default": {**default, "walk_filter_px": s.walk_filter_px},
              "tolerance": TOLERANCE, "rows": [], "events_to_converge": {}}
    for res in sizes:
        lspp, cspp = scaled(lspp0, res), scaled(cspp0, res)
        scenes = {k: DeviceScene(pcb.mitsuba_shapes(), basis, geometry=g,
                                 optics=DeviceOptics(mirror_bounces=k), resolution=res)
                  for k in EVENTS}
        labels = scenes[EVENTS[-1]].pixel_labels(pcb.shape_labels())
        t0 = time.perf_counter()
        series = {name: [OnePassRenderer(scenes[EVENTS[-1]], spp=cspp, seed=sd, **opts)
                         .render_basis() for sd in seeds]
                  for name, opts in (("default", device_transport(s, labels)),
                                     ("old_default", {"mirror_scatters": 2}))}
        log(f"{res}²: the default and old default series, two seeds: "
            f"{time.perf_counter() - t0:.0f} s")
        light5 = {}
        for k in reversed(EVENTS):
            scene = scenes[k]
            for j in caps:
                t0 = time.perf_counter()
                light = class_means(labels, LABELS, [
                    Renderer(scene, spp=lspp, seed=sd).render_one(patterns[j]) for sd in seeds])
                t_light = time.perf_counter() - t0
                t0 = time.perf_counter()
                full = class_means(labels, LABELS, [Renderer(
                    scene, spp=cspp, seed=sd, method="camera_side", mirror_scatters=k,
                    object_interreflection=True).render_one(patterns[j]) for sd in seeds])
                t_cam = time.perf_counter() - t0
                if k == EVENTS[-1]:
                    light5[j] = light
                means = {name: class_means(labels, LABELS, [im[j] for im in imgs])
                         for name, imgs in series.items()}
                row = {"res": res, "events": k, "cap": j,
                       "theta_deg": round(float(np.degrees(basis.theta[j])), 1),
                       "seconds": {"light_tracer": round(t_light, 1),
                                   "camera_side": round(t_cam, 1)},
                       "full_transport_vs_light_tracer": {c: compare(light[c], full[c])
                                                          for c in light},
                       "default_vs_light_tracer": {c: compare(light[c], means["default"][c])
                                                   for c in light},
                       "old_default_vs_light_tracer": {
                           c: compare(light[c], means["old_default"][c]) for c in light},
                       "light_tracer_vs_5_events": {} if k == EVENTS[-1] else {
                           c: compare_paired(light5[j][c], light[c]) for c in light}}
                result["rows"].append(row)
                log(f"{res}², {k} events, cap {j}: full", {
                    c: f"{v['rel']:+.2%} ± {v['se']:.2%}"
                    for c, v in row["full_transport_vs_light_tracer"].items()},
                    "default", {c: f"{v['rel']:+.2%} ± {v['se']:.2%}"
                                for c, v in row["default_vs_light_tracer"].items()},
                    f"(light {t_light:.0f} s, camera {t_cam:.0f} s)")
        result["events_to_converge"][str(res)] = events_to_converge(
            result["rows"], res, list(light5[caps[0]]))
        log(f"{res}²: the light tracer within 0.5 % of 5 events from",
            result["events_to_converge"][str(res)])
        os.makedirs(a.out, exist_ok=True)
        write_json(os.path.join(a.out, "light_tracer_events.json"), result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
