"""The device rung's camera-side series at matched noise: today's estimator against
``device_field`` as it was (issue: the device as the default).

The 60-image basis series of the default board on the default device at 128² (``--res``),
``device_field`` in one pass with 2 scattering events (the scene file's default), in four
configurations at several spp, two seeds per point (three with ``--seeds 3``):
``independent, traced, walk through the objects`` (device_field as it was: independent
sensor samples, the ray to the mirror traced through its mesh, the walk over every
surface), ``multijitter, traced, …`` (stratified sensor samples), ``multijitter, analytic,
…`` (the mirror point from eq. 3), all in one pass, and ``multijitter, analytic, walk on
the mirror at spp/4`` (``object_interreflection = false``, the walk's vertices in a pass
of their own at a quarter of the camera samples, ``walk_rate = 4``), traced one cap at a
time (``wide = false``) as every curve before it, and the same with the defaults now
(``wide = "auto"``: blocks of at most 2¹⁷ camera samples rendered with each group of caps
one wide kernel, traced once; the same bits).
What the default leaves out — the object's own interreflection — is measured from the
same samples: the full walk and the walk on the mirror, both in one pass at the largest
spp of the two analytic curves, differ by that light alone; per class and for the worst
cap.
Noise per class as in ``benchmarks/run.py`` (:func:`benchmarks.run.class_noise`), the time
to a matched noise interpolated on both measured curves (log–log,
:func:`benchmarks.run.interp_time`, never extrapolated) at every noise level both curves
cover. Writes ``OUT/device_sampler.json``; run with
``python -m benchmarks.device_sampler --out out/bench``.
"""
from __future__ import annotations

import argparse
import os
import sys

import numpy as np

from catadioptric.scenes.pcb import LABELS, PCB
from catadioptric.simulator.optics.geometry import DeviceGeometry
from catadioptric.simulator.files.io import write_json
from catadioptric.simulator.optics.patterns import BasisPatterns
from catadioptric.simulator.rendering.render import OnePassRenderer
from catadioptric.simulator.rendering.scene import DeviceScene

from .run import class_noise, curve_point, interp_time, time_to_worst


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/bench")
    ap.add_argument("--res", type=int, default=128)
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args(argv)
    log = lambda *m: print(*m, file=sys.stderr, flush=True)  # noqa: E731
    res = 24 if a.quick else a.res
    # (sampler, connection, walk through the objects, wide kernels) → spp of the curve
    spps = {("independent", "traced", True, False): (8, 16) if a.quick else (16, 32, 64),
            ("multijitter", "traced", True, False): (4, 8) if a.quick else (4, 8, 16, 32),
            ("multijitter", "analytic", True, False): (4, 8) if a.quick else (8, 32, 128, 256),
            ("multijitter", "analytic", False, False): (4, 8) if a.quick else (
                2, 4, 8, 16, 32, 64, 128, 256, 512),
            ("multijitter", "analytic", False, "auto"): (4, 8) if a.quick else (
                1, 2, 4, 8, 16, 32, 64, 128, 256, 512)}
    base, new = (("independent", "traced", True, False),
                 ("multijitter", "analytic", False, "auto"))
    keys = {k: f"{k[0]}, {k[1]}" + (", walk through the objects" if k[2] else
                                     ", walk on the mirror at spp/4")
            + (", wide kernels for small blocks" if k[3] else "")
            for k in spps}  # the curves' names
    g = DeviceGeometry()
    basis = BasisPatterns.regular(g)
    pcb = PCB()
    seeds = tuple(range(1, a.seeds + 1))
    curves, images = {}, {}
    for (sampler, connection, objects, wide), counts in spps.items():
        scene = DeviceScene(pcb.mitsuba_shapes(), basis, geometry=g, resolution=res,
                            sampler=sampler)
        labels = scene.pixel_labels(pcb.shape_labels())
        key = keys[sampler, connection, objects, wide]
        curves[key] = []
        for spp in counts:
            p = curve_point(f"{key} spp {spp}", lambda seed, spp=spp, sc=scene, c=connection,
                            o=objects, w=wide: (
                lambda: OnePassRenderer(sc, spp=spp, seed=seed, mirror_scatters=2,
                                        mirror_connection=c, object_interreflection=o,
                                        walk_rate=1 if o else None, wide=w).render_basis()),
                labels, seeds=seeds, keep=True)
            images[key, spp] = p.pop("images")
            p["spp"] = spp
            curves[key].append(p)
            log(p["config"], round(p["series_seconds"]["median"], 1), "s",
                {k: round(v, 4) for k, v in p["noise"].items()})
    def matched_noise(a_key, b_key):
        """Per class, at noise levels both curves cover: the times and a's / b's."""
        out = {}
        for cls in LABELS:
            ca, cb = curves[a_key], curves[b_key]
            lo = max(min(q["noise"][cls] for q in c) for c in (ca, cb))
            hi = min(max(q["noise"][cls] for q in c) for c in (ca, cb))
            rows = []
            for target in (np.geomspace(lo, hi, 4) if lo <= hi else []):
                ta = interp_time(ca, cls, float(target))
                tb = interp_time(cb, cls, float(target))
                if ta and tb:
                    rows.append({"noise": float(target), "baseline_s": ta, "new_s": tb,
                                 "speedup": ta / tb})
            out[cls] = rows
        return out

    objects = ("multijitter", "analytic", True, False)
    listed = ("multijitter", "analytic", False, False)
    matched = matched_noise(keys[base], keys[new])
    matched_sampler = matched_noise(keys[base], keys[("multijitter", "traced", True, False)])
    matched_connection = matched_noise(keys[("multijitter", "traced", True, False)],
                                       keys[objects])
    matched_walk = matched_noise(keys[objects], keys[listed])
    matched_wide = matched_noise(keys[listed], keys[new])
    # what keeping the walk on the mirror leaves out: with the same seeds both curves draw
    # the same samples, so their difference is the object's own interreflection itself
    spp_c = max(set(spps[objects]) & set(spps[new]))
    scene = DeviceScene(pcb.mitsuba_shapes(), basis, geometry=g, resolution=res)
    labels = scene.pixel_labels(pcb.shape_labels())
    mirror_walk = np.array([OnePassRenderer(scene, spp=spp_c, seed=s, mirror_scatters=2,
                                            walk_rate=1).render_basis() for s in seeds])
    d = images[keys[objects], spp_c] - mirror_walk
    full = images[keys[objects], spp_c].mean(0)
    # the noise (relative to the class mean) of the full walk, of the walk on the mirror and
    # of their difference, the object's own interreflection: whose variance is whose
    walk_noise = {"walk_through_the_objects": next(
                      q["noise"] for q in curves[keys[objects]] if q["spp"] == spp_c),
                  "walk_on_the_mirror": class_noise(mirror_walk, labels),
                  "object_interreflection_term": {
                      cls: float(np.sqrt(np.mean(d.std(axis=0, ddof=1)[:, labels == k] ** 2))
                                 / full[:, labels == k].mean())
                      for k, cls in enumerate(LABELS)}}
    left_out = {}
    for k, cls in enumerate(LABELS):
        sel = labels == k
        per_cap = d.mean(0)[:, sel].mean(1) / full[:, sel].mean(1)
        se = (d[:, :, sel].mean(2).std(0, ddof=1) / np.sqrt(d.shape[0])
              / full[:, sel].mean(1))
        j = int(np.argmax(per_cap))
        left_out[cls] = {"class_mean": float(d.mean(0)[:, sel].mean() / full[:, sel].mean()),
                         "cap_max": float(per_cap[j]), "cap_max_se": float(se[j]),
                         "cap_max_index": j, "cap_max_theta_deg": float(np.degrees(basis.theta[j]))}
    worst = min((r["speedup"] for rows in matched.values() for r in rows), default=None)
    # the 2 % series: the time at which the worst class of the default (stratified) curve
    # reaches 2 %, interpolated between measured points; None where no point reaches it
    pts = curves[keys[new]]
    t2 = time_to_worst(pts, 0.02)
    result = {"resolution": res, "m": basis.m, "mirror_scatters": 2, "seeds": seeds,
              "curves": curves, "baseline": keys[base], "new": keys[new],
              "matched": matched, "speedup_worst": worst,
              "matched_sampler_only": matched_sampler,
              "matched_connection_only": matched_connection,
              "matched_walk_on_the_mirror_only": matched_walk,
              "matched_wide_kernels_only": matched_wide,
              # the object's own interreflection (left out by the default), relative to the
              # class's mean: over all caps, and the largest cap (± its SE), at spp_c
              "object_interreflection_left_out": {"spp": spp_c, "by_class": left_out,
                                                  "noise_one_pass": walk_noise},
              # the keys of the device-as-default work: against device_field as it was
              # (independent samples), and the 2 % series time (None: not reached at the
              # measured points, never extrapolated)
              "device_speedup_matched_noise_worst_class": worst,
              "device_series_128_2pct_seconds": t2 if res == 128 else None,
              "worst_noise_at_most_samples": max(pts[-1]["noise"].values()) if pts else None}
    os.makedirs(a.out, exist_ok=True)
    write_json(os.path.join(a.out, "device_sampler.json"), result)
    log(f"matched-noise speed-up ({keys[new]} against {keys[base]}):",
        {c: [round(r["speedup"], 2) for r in rows] for c, rows in matched.items()},
        "worst", worst)
    return 0


if __name__ == "__main__":
    sys.exit(main())
