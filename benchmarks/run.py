"""Speed against noise, measured in one run on this machine: ``make bench``.

For each renderer of the 60-image basis series of the PCB (96² px unless noted):

- per pattern, Mitsuba ``direct`` (16 emitter samples, one BSDF sample, MIS) inside the
  layer's ``deterministic`` wrapper, at ≥ 4 sample counts; timed on the caps in ``CAPS`` and
  scaled to 60;
- one pass (``reflectance_field``) at ≥ 4 sample counts; the local rung (no shadow rays);
  more cap samples per camera sample (``cap_samples``); BSDF sampling with MIS;

every point rendered with 3 seeds: the time is the median of the three (with the spread),
the noise per class is the per-pixel standard deviation over the three renders divided by
the class mean. Noise against time is then a curve per renderer and class; a speed-up *at
matched noise* is the ratio of the times at which two curves reach the same noise, by
interpolation in log–log between measured points (no extrapolation: only noise levels both
curves span). Every class is reported; the headline is the worst class.

Also measured, not extrapolated: the 60-image series at 256² with ≤ 1 % noise on every
class (the time interpolated between the measured sample counts that bracket 1 %), the
device rung at 128² with ≤ 2 % (the camera-side one-pass renderer), scaling with pixels and
m, and a kernel profile (Dr.Jit kernel history) of one render.

Writes ``OUT/bench.json`` (every raw point) and ``OUT/bench.png``.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time

import numpy as np

from catadioptric.scenes.pcb import LABELS, PCB
from catadioptric.simulator.optics.geometry import DeviceGeometry
from catadioptric.simulator.files.io import write_json
from catadioptric.simulator.optics.patterns import BasisPatterns, basis_series
from catadioptric.simulator.rendering.render import OnePassRenderer, Renderer
from catadioptric.simulator.runtime import dr, mi
from catadioptric.simulator.rendering.scene import DeviceScene, DistantScene

CAPS = [0, 1, 20, 21, 50, 51]  # two caps on each of rings 1, 3, 4
SEEDS = (1, 2, 3)


def class_noise(renders, labels) -> dict:
    """Relative per-pixel noise per class from independent renders (r, k, H, W): the
    per-pixel standard deviation over the renders (ddof 1), RMS over the class's pixels and
    images, over the class mean."""
    r = np.asarray(renders, dtype=np.float64)
    sd = r.std(axis=0, ddof=1)
    mean = r.mean(axis=0)
    return {name: float(np.sqrt(np.mean(sd[:, labels == k] ** 2)) / np.mean(mean[:, labels == k]))
            for k, name in enumerate(LABELS)}


def measure(make, seeds=SEEDS, scale=1.0, compiled: bool = False):
    """Render with each seed; returns images (r, k, H, W), median and spread of the times.
    ``compiled``: the caller has compiled the kernels already (no warm-up render)."""
    if not compiled:
        make(99)()  # compile once (kernels are cached)
    imgs, times = [], []
    for s in seeds:
        fn = make(s)
        t0 = time.perf_counter()
        out = fn()
        dr.sync_thread()
        times.append((time.perf_counter() - t0) * scale)
        imgs.append(out)
    return np.array(imgs), {"median": statistics.median(times), "min": min(times),
                            "max": max(times), "all": times}


def curve_point(label, make, labels, keep: bool = False, **kw):
    """A curve's point: its time and noise (``keep``: with the images, under "images")."""
    imgs, t = measure(make, **kw)
    out = {"config": label, "series_seconds": t, "noise": class_noise(imgs, labels)}
    if keep:
        out["images"] = imgs
    return out


def until_noise(target, spps, renderer, labels, name, log):
    """Curve points of ``renderer(spp, seed)`` at increasing sample counts, stopping at the
    first whose worst class is within ``target`` (relative noise)."""
    points = []
    for spp in spps:
        points.append({**curve_point(f"spp {spp}", lambda seed, spp=spp: (
            lambda: renderer(spp, seed).render_basis()[CAPS]), labels), "spp": spp})
        log(name, points[-1]["config"], round(points[-1]["series_seconds"]["median"], 1), "s",
            {k: round(v, 4) for k, v in points[-1]["noise"].items()})
        if max(points[-1]["noise"].values()) <= target:
            break
    return points


def interp_time(points, cls, target):
    """Time at which a renderer's noise for ``cls`` reaches ``target`` (log–log
    interpolation between measured points; None outside the measured range)."""
    pts = sorted((p["noise"][cls], p["series_seconds"]["median"]) for p in points)
    for (n0, t0), (n1, t1) in zip(pts, pts[1:]):
        if n0 <= target <= n1:
            if n1 == n0:
                return t0
            a = (np.log(target) - np.log(n0)) / (np.log(n1) - np.log(n0))
            return float(np.exp(np.log(t0) + a * (np.log(t1) - np.log(t0))))
    return None


def time_to_worst(points, target: float = 0.02):
    """Seconds at which a curve's worst class reaches ``target`` (relative noise):
    log–log interpolation between the two measured points around it (ordered by spp); the
    first point's time where it is already within; None where no measured point reaches it
    (never extrapolated)."""
    for q0, q1 in zip(points, points[1:]):
        w0, w1 = max(q0["noise"].values()), max(q1["noise"].values())
        if w0 > target >= w1:
            u = (np.log(target) - np.log(w0)) / (np.log(w1) - np.log(w0))
            t0, t1 = q0["series_seconds"]["median"], q1["series_seconds"]["median"]
            return float(np.exp(np.log(t0) + u * (np.log(t1) - np.log(t0))))
    if points and max(points[0]["noise"].values()) <= target:
        return points[0]["series_seconds"]["median"]
    return None


def matched_speedup(fast, slow, cls):
    """Speed-ups at matched noise over the noise range both curves span: at their geometric
    mid-point and at its ends (the worst is quoted)."""
    lo = max(min(p["noise"][cls] for p in fast), min(p["noise"][cls] for p in slow))
    hi = min(max(p["noise"][cls] for p in fast), max(p["noise"][cls] for p in slow))
    if lo > hi:
        return None
    out = {}
    for name, target in (("low_noise", lo), ("mid", float(np.sqrt(lo * hi))), ("high_noise", hi)):
        tf, ts = interp_time(fast, cls, target), interp_time(slow, cls, target)
        if tf and ts:
            out[name] = {"noise": target, "speedup": ts / tf}
    return {**out, "worst": min(v["speedup"] for v in out.values())} if out else None


def profile(renderer_fn) -> dict:
    """Kernel history of one render: kernels launched, operations, execution time."""
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    dr.kernel_history()
    renderer_fn()
    dr.sync_thread()
    h = dr.kernel_history()
    dr.set_flag(dr.JitFlag.KernelHistory, False)
    ks = [k for k in h if k.get("type") == dr.KernelType.JIT] or h
    exe = sorted(ks, key=lambda k: -k.get("execution_time", 0))
    return {"kernels": len(ks), "execution_ms": round(sum(k.get("execution_time", 0) for k in ks), 1),
            "codegen_ms": round(sum(k.get("codegen_time", 0) for k in ks), 1),
            "largest": [{"ops": k.get("operation_count"), "size": k.get("size"),
                         "ms": round(k.get("execution_time", 0), 2)} for k in exe[:5]]}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--out", default="out/bench")
    p.add_argument("--res", type=int, default=96)
    p.add_argument("--quick", action="store_true", help="small images, few points (a smoke test)")
    a = p.parse_args(argv)
    os.makedirs(a.out, exist_ok=True)
    log = lambda *x: print(*x, file=sys.stderr, flush=True)  # noqa: E731
    res = 32 if a.quick else a.res
    g = DeviceGeometry()
    basis = BasisPatterns.regular(g)
    pcb = PCB()
    shapes = pcb.mitsuba_shapes()
    scene = DistantScene(shapes, basis, resolution=res, max_depth=2)
    labels = scene.pixel_labels(pcb.shape_labels())
    series = [basis_series(basis)[j] for j in CAPS]
    scale = basis.m / len(CAPS)
    result = {"machine": {"cpus": os.cpu_count(), "variant": mi.variant()}, "res": res,
              "caps_timed_per_pattern": CAPS, "seeds": list(SEEDS),
              "noise_definition": "per-pixel std over 3 seeds / class mean, RMS per class"}

    def one_pass(spp, **kw):
        return lambda seed: (lambda: OnePassRenderer(scene, spp=spp, seed=seed, **kw)
                             .render_basis()[CAPS])

    def per_pattern(spp, es=16):
        return lambda seed: (lambda: Renderer(scene, spp=spp, seed=seed, emitter_samples=es)
                             .render(series))

    spps_one = (16, 64) if a.quick else (64, 128, 256, 512, 1024)
    spps_per = (4, 8) if a.quick else (8, 16, 32, 64)
    curves = {}
    curves["per_pattern_direct_es16"] = [
        curve_point(f"spp {s} × 16 emitter samples", per_pattern(s), labels, scale=scale)
        for s in spps_per]
    curves["one_pass"] = [curve_point(f"spp {s}", one_pass(s), labels) for s in spps_one]
    curves["one_pass_local"] = [curve_point(f"spp {s}, no shadow rays",
                                            one_pass(s, shadow_rays=False), labels)
                                for s in spps_one[:4]]
    curves["one_pass_cap_samples_4"] = [curve_point(f"spp {s} × 4 cap samples",
                                                    one_pass(s, cap_samples=4), labels)
                                        for s in [x // 4 for x in spps_one[1:5]] if s >= 4]
    curves["one_pass_bsdf_mis"] = [curve_point(f"spp {s}, + BSDF sample (MIS)",
                                               one_pass(s, bsdf_sampling=True), labels)
                                   for s in spps_one[:4]]
    for name, pts in curves.items():
        for q in pts:
            log(name, q["config"], round(q["series_seconds"]["median"], 2), "s",
                {k: round(v, 4) for k, v in q["noise"].items()})
    result["curves"] = curves
    ref = curves["per_pattern_direct_es16"]
    result["speedup_matched_noise"] = {
        name: {cls: matched_speedup(pts, ref, cls) for cls in LABELS}
        for name, pts in curves.items() if name != "per_pattern_direct_es16"}
    one = result["speedup_matched_noise"]["one_pass"]
    worst = [v["worst"] for v in one.values() if v]
    result["speedup_matched_noise_worst_class"] = min(worst) if worst else None
    result["speedup_matched_noise_by_class"] = {c: (v["worst"] if v else None)
                                                for c, v in one.items()}
    log("speed-up at matched noise (one pass / per pattern):", result["speedup_matched_noise_by_class"])

    # the 256² series with ≤ 1 % noise on every class: measured at sample counts that
    # bracket it, the time interpolated between them (no extrapolation)
    res_big = 48 if a.quick else 256
    sc256 = DistantScene(shapes, basis, resolution=res_big, max_depth=2)
    lab256 = sc256.pixel_labels(pcb.shape_labels())
    pts256 = until_noise(0.01, (16, 64) if a.quick else (64, 128, 256, 512, 1024),
                         lambda spp, seed: OnePassRenderer(sc256, spp=spp, seed=seed),
                         lab256, f"{res_big}²", log)
    worst_cls = lambda q: max(q["noise"].values())  # noqa: E731
    t1 = None
    for q0, q1 in zip(pts256, pts256[1:]):
        if worst_cls(q0) > 0.01 >= worst_cls(q1):
            f = (np.log(0.01) - np.log(worst_cls(q0))) / (np.log(worst_cls(q1)) - np.log(worst_cls(q0)))
            t1 = float(np.exp(np.log(q0["series_seconds"]["median"]) + f * (
                np.log(q1["series_seconds"]["median"]) - np.log(q0["series_seconds"]["median"]))))
    if t1 is None and pts256 and worst_cls(pts256[0]) <= 0.01:
        t1 = pts256[0]["series_seconds"]["median"]
    result["series_256"] = {"res": res_big, "points": pts256}
    result["series_256_1pct_seconds"] = t1
    log("series at 1 % on every class:", t1)

    # the device rung: 128², ≤ 2 % on every class (camera side, one pass)
    res_dev = 24 if a.quick else 128
    dev = DeviceScene(shapes, basis, geometry=g, resolution=res_dev)
    lab_dev = dev.pixel_labels(pcb.shape_labels())
    pts_dev = until_noise(0.02, (8, 16) if a.quick else (32, 64),
                          lambda spp, seed: OnePassRenderer(dev, spp=spp, seed=seed,
                                                            mirror_scatters=2),
                          lab_dev, f"device {res_dev}²", log)
    result["device_128"] = {"res": res_dev, "mirror_scatters": 2, "points": pts_dev,
                            "note": "camera side, one pass; measured at the sample counts "
                                    "listed (each doubling doubles the time)",
                            "seconds_at_2pct": next((q["series_seconds"]["median"]
                                                     for q in pts_dev
                                                     if max(q["noise"].values()) <= 0.02), None)}

    # scaling with pixels and with m (one pass, spp 64)
    scaling = {"pixels": [], "m": []}
    for r in ((24, 48) if a.quick else (48, 96, 192)):
        sc = DistantScene(shapes, basis, resolution=r, max_depth=2)
        _, t = measure(lambda seed, sc=sc: (lambda: OnePassRenderer(sc, spp=64, seed=seed)
                                            .render_basis()))
        scaling["pixels"].append({"res": r, "pixels": r * r, "seconds": t})
    for m in ((15, 30) if a.quick else (15, 30, 60, 120)):
        b = BasisPatterns.regular(g, m=m)
        sc = DistantScene(shapes, b, resolution=res, max_depth=2)
        _, t = measure(lambda seed, sc=sc: (lambda: OnePassRenderer(sc, spp=64, seed=seed)
                                            .render_basis()))
        scaling["m"].append({"m": m, "seconds": t})
    result["scaling"] = scaling
    result["profile"] = {
        "one_pass_spp64": profile(lambda: OnePassRenderer(scene, spp=64, seed=5).render_basis()),
        "per_pattern_one_cap": profile(lambda: Renderer(scene, spp=64, seed=5,
                                                        emitter_samples=16).render(series[:1]))}
    write_json(os.path.join(a.out, "bench.json"), result)
    charts(result, a.out)
    print(json.dumps({k: result[k] for k in ("speedup_matched_noise_worst_class",
                                               "series_256_1pct_seconds")}, indent=1))


def charts(r, out):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from catadioptric.simulator.files.io import atomic_path
    fig, axes = plt.subplots(1, 4, figsize=(21, 4.4))
    for ax, cls in zip(axes[:3], LABELS):
        for i, (name, pts) in enumerate(r["curves"].items()):
            t = [p["series_seconds"]["median"] for p in pts]
            lo = [p["series_seconds"]["median"] - p["series_seconds"]["min"] for p in pts]
            hi = [p["series_seconds"]["max"] - p["series_seconds"]["median"] for p in pts]
            ax.errorbar(t, [p["noise"][cls] for p in pts], xerr=[lo, hi], fmt="o-",
                        color=f"C{i}", label=name, capsize=2, ms=4)
        ax.set(xscale="log", yscale="log", xlabel="time for the 60-image series [s]",
               ylabel="relative noise per pixel", title=f"{cls}: noise against time")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=6)
    ax = axes[3]
    for name, key in (("256² one pass", "series_256"), ("device 128², one pass", "device_128")):
        pts = r[key]["points"]
        ax.plot([p["series_seconds"]["median"] for p in pts],
                [max(p["noise"].values()) for p in pts], "o-", label=name + " (worst class)")
    ax.axhline(0.01, color="k", ls=":", lw=1)
    ax.axhline(0.02, color="k", ls="--", lw=1)
    ax.set(xscale="log", yscale="log", xlabel="series time [s]", ylabel="worst-class noise",
           title="targets: 1 % at 256² (distant), 2 % at 128² (device)")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3, which="both")
    with atomic_path(os.path.join(out, "bench.png"), suffix=".png") as tmp:
        fig.savefig(tmp, dpi=100, bbox_inches="tight", format="png")
    plt.close(fig)


if __name__ == "__main__":
    main()
