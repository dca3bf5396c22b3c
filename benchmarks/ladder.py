"""The fidelity ladder, time against error on the PCB: ``make bench`` (after ``run.py``).

Rungs (design notes): *device* (projector + ideal lens + GGX mirror, light-traced with
``ptracer``, and the same scene from the camera side: per pattern and one pass),
*collimated* (``directionalarea`` beam + mirror, ``ptracer``), *distant* (envmap: Mitsuba
``direct`` per pattern, and the one-pass reflectance field) and *local* (the distant rung's
one pass without shadow rays). For each, the series time (60 images; per-pattern renderers
timed on the caps in ``CAPS`` and scaled to 60) and the relative RMS error of the images
against the top rung's reference: the *light tracer* at a high sample count
(:data:`REFERENCE_EVENTS` scattering events after the lens, mirror and object alike: the
mirror's and the object's interreflection included, converged to 0.5 % per cap at 4 on
this board, ``benchmarks.light_tracer_events``), which shares no code with the
camera-side renderers. The camera side renders the commands' default transport
(:data:`DEFAULT_TRANSPORT`: 4 events, the walk through the objects, the one pass's walk
filtered over 5² px as the commands' series) and, beside it, the old default's (2 events,
the walk on the mirror). Each contender runs twice with independent seeds: ``noise`` is the part of the
error that is sampling noise, ``excess`` what remains in quadrature once the reference's own
noise is removed too (for the distant rungs, the physical gap: parallax, the mirror lobe off
F, glints from the hole's edge). The local rung is also compared with the distant rung (what
leaving out the shadow rays costs on this object).

Writes ``OUT/ladder.json`` and ``OUT/ladder.png``.
"""
from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

from catadioptric.scenes.pcb import PCB
from catadioptric.simulator.optics.device import DeviceOptics
from catadioptric.simulator.optics.geometry import DeviceGeometry
from catadioptric.simulator.files.io import atomic_path, write_json
from catadioptric.simulator.optics.patterns import BasisPatterns, basis_series
from catadioptric.simulator.rendering.render import OnePassRenderer, Renderer
from catadioptric.simulator.runtime import mi
from catadioptric.simulator.rendering.scene import DeviceScene, DistantScene

CAPS = [0, 1, 20, 21, 50, 51]
#: scattering events of the light tracer (the reference and its rungs)
REFERENCE_EVENTS = 5
#: the commands' default camera-side transport (scenes/pcb.toml [render]) and the old one
DEFAULT_TRANSPORT = {"mirror_scatters": 4, "object_interreflection": True}
OLD_TRANSPORT = {"mirror_scatters": 2, "object_interreflection": False}


def class_bias(img, img_diff, ref, ref_diff, labels) -> dict:
    """Per class, the mean of a rung's two renders against the reference's over the class's
    pixels, relative to the reference, per cap: the largest |difference| and its SE (from
    each side's two renders; ``ref_diff`` is the second reference render minus their mean),
    and over all caps (the class mean). What a rung's approximation does to each class, beyond the RMS."""
    from catadioptric.scenes.pcb import LABELS
    out = {}
    for k, name in enumerate(LABELS):
        sel = labels == k
        if not sel.any():
            continue
        r = ref[:, sel].mean(1)
        d = img[:, sel].mean(1) / r - 1
        # the SE of a mean of two renders is half their difference (one degree of freedom)
        se = np.sqrt((img_diff[:, sel].mean(1) / 2) ** 2 + ref_diff[:, sel].mean(1) ** 2) / r
        j = int(np.argmax(np.abs(d)))
        out[name] = {"class_mean": float(img[:, sel].mean() / ref[:, sel].mean() - 1),
                     "cap_max_abs": float(abs(d[j])), "cap_max_se": float(se[j]),
                     "cap_max": CAPS[j]}
    return out


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--out", default="out/bench")
    p.add_argument("--res", type=int, default=48)
    p.add_argument("--quick", action="store_true", help="tiny images and counts (smoke test)")
    a = p.parse_args(argv)
    if a.quick:
        a.res = 16
    os.makedirs(a.out, exist_ok=True)
    log = lambda *x: print(*x, file=sys.stderr, flush=True)  # noqa: E731
    g = DeviceGeometry()
    basis = BasisPatterns.regular(g)
    pcb = PCB()
    shapes = pcb.mitsuba_shapes()
    dev = DeviceScene(shapes, basis, geometry=g, resolution=a.res,
                      optics=DeviceOptics(mirror_bounces=REFERENCE_EVENTS))
    col = DeviceScene(shapes, basis, geometry=g, rung="collimated", resolution=a.res)
    dis = DistantScene(shapes, basis, resolution=a.res, max_depth=2)
    labels = pcb.pixel_labels(dev.pixel_points(4))
    mask = labels >= 0
    series = [basis_series(basis)[j] for j in CAPS]
    scale = len(basis.theta) / len(CAPS)

    def per_pattern(make):
        def run(seed):
            r = make(seed)
            r.render(series[:1])  # compile
            t0 = time.perf_counter()
            imgs = r.render(series)
            return imgs, (time.perf_counter() - t0) * scale
        return run

    def one_pass(make):
        def run(seed):
            make(seed + 100).render_basis()  # compile
            t0 = time.perf_counter()
            imgs = make(seed).render_basis()[CAPS]
            return imgs, time.perf_counter() - t0
        return run

    t0 = time.perf_counter()
    ref_spp = 256 if a.quick else 16384
    ref = Renderer(dev, spp=ref_spp, seed=7).render(series)
    ref2 = Renderer(dev, spp=ref_spp, seed=8).render(series)
    t_ref = time.perf_counter() - t0
    ref = 0.5 * (ref + ref2)  # the reference: mean of two light-tracer renders
    ref_noise = float(np.sqrt(np.mean(((ref2 - ref) ** 2)[:, mask]) / np.mean(ref[:, mask] ** 2)))
    log(f"reference (light tracer, spp {ref_spp} × 2): {t_ref:.0f} s, noise {ref_noise:.4f}")
    q = 16 if a.quick else 1  # smoke test: sixteen times fewer samples

    def sp(*v):
        return [max(1, x // q) for x in v]

    rungs = {
        "device / ptracer": [(f"spp {s}", per_pattern(lambda seed, s=s: Renderer(
            dev, spp=s, seed=seed))) for s in sp(256, 1024, 4096)],
        "collimated / ptracer": [(f"spp {s}", per_pattern(lambda seed, s=s: Renderer(
            col, spp=s, seed=seed))) for s in sp(256, 1024, 4096)],
        "device / camera side": [(f"spp {s} × 4", per_pattern(
            lambda seed, s=s: Renderer(dev, spp=s, seed=seed, emitter_samples=4,
                                       method="camera_side", walk_filter=2, labels=labels,
                                       **DEFAULT_TRANSPORT)))
            for s in sp(16, 64)],
        "device / one pass": [(f"spp {s}", one_pass(lambda seed, s=s: OnePassRenderer(
            dev, spp=s, seed=seed, walk_filter=2, labels=labels, **DEFAULT_TRANSPORT)))
            for s in sp(64, 256, 1024)],
        "device / camera side, old default (2 events, the walk on the mirror)": [
            (f"spp {s} × 4", per_pattern(lambda seed, s=s: Renderer(
                dev, spp=s, seed=seed, emitter_samples=4, method="camera_side",
                **OLD_TRANSPORT))) for s in sp(64)],
        "device / one pass, old default (2 events, the walk on the mirror)": [
            (f"spp {s}", one_pass(lambda seed, s=s: OnePassRenderer(
                dev, spp=s, seed=seed, **OLD_TRANSPORT))) for s in sp(256, 1024)],
        "distant / direct": [(f"spp 64 × es {e}", per_pattern(lambda seed, e=e: Renderer(
            dis, spp=64, seed=seed, emitter_samples=e))) for e in (4, 16)],
        "distant / one pass": [(f"spp {s}", one_pass(lambda seed, s=s: OnePassRenderer(
            dis, spp=s, seed=seed))) for s in sp(256, 1024)],
        "local / one pass (no shadow rays)": [(f"spp {s}", one_pass(
            lambda seed, s=s: OnePassRenderer(dis, spp=s, seed=seed, shadow_rays=False)))
            for s in sp(256, 1024)],
    }
    norm = np.sqrt(np.mean(ref[:, mask] ** 2))
    result = {"res": a.res, "caps": CAPS, "reference": {
        "renderer": f"device, light tracer (ptracer), spp {ref_spp}, 2 seeds averaged, "
                    f"{REFERENCE_EVENTS} scattering events",
        "seconds_6_caps": t_ref,
        "relative_noise": ref_noise}, "rungs": {}, "machine": {"cpus": os.cpu_count(),
                                                             "variant": mi.variant()}}
    for rung, configs in rungs.items():
        rows = []
        for label, run in configs:
            (i1, t), (i2, _) = run(1), run(2)
            err = float(np.sqrt(np.mean(((i1 - ref)[:, mask]) ** 2)) / norm)
            noise = float(np.sqrt(np.mean(((i1 - i2)[:, mask]) ** 2) / 2) / norm)
            excess = float(np.sqrt(max(0.0, err ** 2 - noise ** 2 - ref_noise ** 2)))
            rows.append({"config": label, "series_seconds": t, "relative_rms_error": err,
                         "noise": noise, "excess": excess,
                         "by_class": class_bias(0.5 * (i1 + i2), i1 - i2, ref, ref2 - ref,
                                                labels)})
            log(rung, rows[-1])
        result["rungs"][rung] = rows
    # what leaving out the shadow rays costs on this object: local against distant, one pass
    hi = max(1, 1024 // q)
    d1, d2 = (OnePassRenderer(dis, spp=hi, seed=s).render_basis()[CAPS] for s in (3, 4))
    l1 = OnePassRenderer(dis, spp=hi, seed=5, shadow_rays=False).render_basis()[CAPS]
    nd = np.sqrt(np.mean((d1 + d2) ** 2 / 4))
    diff = l1 - 0.5 * (d1 + d2)
    result["local_vs_distant"] = {
        "relative_rms": float(np.sqrt(np.mean(diff[:, mask] ** 2)) / nd),
        "noise": float(np.sqrt(np.mean((d1 - d2)[:, mask] ** 2) / 2 * 1.5) / nd),
        "mean_ratio": float(l1[:, mask].mean() / (0.5 * (d1 + d2))[:, mask].mean()),
        "note": "local (no shadow rays) minus the mean of two distant renders; noise: one "
                "render's plus the mean's (×1.5 of one render's variance)"}
    log("local vs distant", result["local_vs_distant"])
    write_json(os.path.join(a.out, "ladder.json"), result)

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7, 5))
    for rung, rows in result["rungs"].items():
        ax.loglog([r["series_seconds"] for r in rows], [r["relative_rms_error"] for r in rows],
                  "o-", label=rung)
    ax.set(xlabel="time for the 60-image series [s]",
           ylabel="relative RMS error vs the device reference",
           title=f"fidelity ladder on the PCB ({a.res}² px)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    with atomic_path(os.path.join(a.out, "ladder.png"), suffix=".png") as tmp:
        fig.savefig(tmp, dpi=100, bbox_inches="tight", format="png")
    plt.close(fig)


if __name__ == "__main__":
    main()
