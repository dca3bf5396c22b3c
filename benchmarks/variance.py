"""Where the device rung's variance comes from (issue: the device as the default).

The camera-side estimator of the device rung (``device_field``,
:mod:`catadioptric.simulator.rendering.integrators.device_field`) draws, per camera sample, a point
x on the object (the pixel footprint), a walk x → x₁ → … of ``mirror_scatters`` − 1 BSDF
samples (the mirror's interreflection), and per cap K projector-plane points p uniform over
the cap's disk, each connected to x (and to every walk vertex) through R(p) on the mirror
with a shadow ray x → R and the beam's ray R → lens. Its variance per camera sample splits
into nested terms, measured here from independent renders (per-pixel variance over
``--seeds`` seeds, ddof 1) of the default board on the default device:

- *cap sampling* (first scattering of the beam by the mirror, the shadow ray and the object's
  BSDF lobe, all inside the integral over the cap): the part that falls as 1/K,
  V_cap = (V(K=1) − V(K=K₂)) / (1 − 1/K₂), single scatter;
- *pixel footprint* (what remains with many cap samples): V(K=K₂) − V_cap/K₂;
- *each further scattering event*: the increase of V(K=K₂) from mirror_scatters n − 1 to n;
  the second split by where the walk's vertex lies — on the mirror (the walk kept there,
  ``object_interreflection = false``) or on the object (the rest);
- the *object's BSDF lobe* inside V_cap: the same board with every metal's α raised to
  ``--rough-alpha`` (a broader lobe; its class means change too, so the comparison is of
  relative variances);
- the *shadow ray*: the fraction of cap samples whose connection is blocked or leaves the
  mirror (the binary part of the integrand), and the relative variance a Bernoulli factor
  with that fraction adds, (1 − v)/v;
- the *sampler*: the same default configuration with the scene's sensor sampling
  stratified (``multijitter``: every dimension of the camera sample, the cap samples
  included, stratified over a pixel's spp samples) instead of independent.

Every variance is relative to the class's mean squared and multiplied by the camera samples
per pixel: a "relative variance per camera sample", so the noise of a render at spp
samples is √(V/spp). Written to ``OUT/variance.json``; run with
``python -m benchmarks.variance --out out/bench`` (``--quick`` for a smoke run).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

from catadioptric.scenes.pcb import LABELS, PCB, PCBParams
from catadioptric.simulator.optics.geometry import DeviceGeometry, cap_disk
from catadioptric.simulator.files.io import write_json
from catadioptric.simulator.optics.patterns import BasisPatterns
from catadioptric.simulator.rendering.render import OnePassRenderer
from catadioptric.simulator.runtime import dr
from catadioptric.simulator.rendering.scene import DeviceScene

#: two caps on each of rings 1, 3 and 4 of the default basis (as benchmarks/run.py)
CAPS = [0, 1, 20, 21, 50, 51]


def sub_basis(basis: BasisPatterns, caps) -> BasisPatterns:
    return BasisPatterns(theta=basis.theta[caps], phi=basis.phi[caps], delta=basis.delta,
                         theta_min=basis.theta_min, theta_max=basis.theta_max)


def relative_variance(renders, labels, spp: int, *, se: bool = False) -> dict:
    """Per class: spp × mean over the class's pixels and the caps of the per-pixel variance
    (over the renders, ddof 1), over the class's mean squared. With ``se``: (value, its
    standard error from the spread of the per-pixel variances over the class's pixels)."""
    r = np.asarray(renders, dtype=np.float64)  # (seeds, caps, H, W)
    var = r.var(axis=0, ddof=1)
    mean = r.mean(axis=0)
    out = {}
    for k, name in enumerate(LABELS):
        sel = labels == k
        norm = spp / np.mean(mean[:, sel]) ** 2
        per_pixel = var[:, sel].mean(axis=0) * norm
        v = float(per_pixel.mean())
        out[name] = (v, float(per_pixel.std(ddof=1) / np.sqrt(per_pixel.size))) if se else v
    return out


def render_config(scene, labels, *, spp, cap_samples, scatters, seeds, objects=True):
    """Renders of ``scene`` with each seed, in one pass (``walk_rate`` 1), the walk over
    every surface (``objects``) or the mirror alone: the per-class relative variance per
    camera sample (with its SE), the time per render (compile excluded) and the class
    means."""
    imgs, t = [], 0.0
    kw = dict(cap_samples=cap_samples, mirror_scatters=scatters, walk_rate=1,
              object_interreflection=objects)
    # compiled first, at the same spp (a stratified stream's kernel differs from the one
    # of spp 1), so that the times are the renders' own
    OnePassRenderer(scene, spp=spp, seed=99, **kw).render_basis()
    for s in seeds:
        t0 = time.perf_counter()
        imgs.append(OnePassRenderer(scene, spp=spp, seed=s, **kw).render_basis())
        dr.sync_thread()
        t += time.perf_counter() - t0
    imgs = np.array(imgs)
    rv = relative_variance(imgs, labels, spp, se=True)
    return {"spp": spp, "cap_samples": cap_samples, "mirror_scatters": scatters,
            "object_interreflection": objects, "seconds_per_render": round(t / len(seeds), 2),
            "relative_variance": {c: v for c, (v, _) in rv.items()},
            "relative_variance_se": {c: e for c, (_, e) in rv.items()},
            "mean": {name: float(imgs.mean(axis=0)[:, labels == k].mean())
                     for k, name in enumerate(LABELS)}}


def blocked_fraction(scene, labels, *, n_per_pixel: int = 64, seed: int = 5) -> dict:
    """Per class, the fraction of cap samples whose shadow ray x → R(p) is blocked or misses
    the mirror, or whose p lies off the mirror's annulus (single scatter, from the pixel
    centre): NumPy samples of p over each cap, traced with Mitsuba's ray queries. The
    beam's ray R → lens plane is not traced: it passes outside the hole, where nothing
    but the mirror is."""
    from catadioptric.simulator.runtime import mi
    g = scene.geometry
    f = g.focal_length_mm
    basis = scene.light.basis
    pts = scene.pixel_points(1)[:, :, 0, :]  # (H, W, 2) board points [mm]
    rng = np.random.default_rng(seed)
    lab = labels.ravel()
    keep = lab >= 0
    xy = pts.reshape(-1, 2)[keep]
    cls = lab[keep]
    mirror = [s for s in scene.scene.shapes() if s.id() == "mirror"][0]
    out = {name: [] for name in LABELS}
    for j in range(basis.m):
        cx, cy, rad = cap_disk(float(basis.theta[j]), float(basis.phi[j]), basis.delta, f)
        n = xy.shape[0] * n_per_pixel
        r = rad * np.sqrt(rng.random(n))
        ph = 2 * np.pi * rng.random(n)
        px = cx + r * np.cos(ph)
        py = cy + r * np.sin(ph)
        x = np.repeat(xy, n_per_pixel, axis=0)
        # from just above the tallest pad (ENIG on copper ≈ 40 µm): what leaves the board
        origin = np.stack([x[:, 0], x[:, 1], np.full(n, 0.1)], 1)
        target = np.stack([px, py, f - (px ** 2 + py ** 2) / (4 * f)], 1)
        d = target - origin
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        ray = mi.Ray3f(mi.Point3f(*[origin[:, i].astype(np.float32) for i in range(3)]),
                       mi.Vector3f(*[d[:, i].astype(np.float32) for i in range(3)]))
        si = scene.scene.ray_intersect(ray)
        hit = np.array(si.is_valid()) & (np.array(si.shape == mi.ShapePtr(mirror)))
        rho = np.hypot(px, py)
        inside = (rho >= g.hole_radius_mm) & (rho <= g.rim_radius_mm)
        ok = hit & inside
        c = np.repeat(cls, n_per_pixel)
        for k, name in enumerate(LABELS):
            out[name].append(float(1 - ok[c == k].mean()))
    return {name: float(np.mean(v)) for name, v in out.items()}


def decompose(runs: dict, k2: int) -> dict:
    """The terms (module docstring) per class from the measured configurations, each as
    [value, standard error] (the SEs of the variances combined in quadrature)."""
    v = {key: r["relative_variance"] for key, r in runs.items()}
    e = {key: r["relative_variance_se"] for key, r in runs.items()}
    terms = {}
    for name in LABELS:
        def comb(*parts):  # Σ c·V[key] and its SE
            val = sum(c * v[k][name] for c, k in parts)
            return [val, float(np.sqrt(sum((c * e[k][name]) ** 2 for c, k in parts)))]
        c = 1 / (1 - 1 / k2)
        terms[name] = {
            "cap_sampling (K = 1)": comb((c, "s1_k1"), (-c, "s1_kN")),
            "pixel_footprint": comb((-c / k2, "s1_k1"), (1 + c / k2, "s1_kN")),
            f"second_event (K = {k2})": comb((1, "s2_kN"), (-1, "s1_kN")),
            f"third_event (K = {k2})": comb((1, "s3_kN"), (-1, "s2_kN")),
            # the second event split by where the walk's vertex lies (same samples)
            f"second_event, vertex on the mirror (K = {k2})": comb((1, "s2m_kN"),
                                                                   (-1, "s1_kN")),
            f"second_event, vertex on the object (K = {k2})": comb((1, "s2_kN"),
                                                                   (-1, "s2m_kN")),
            "second_event, vertex on the object (K = 1)": comb((1, "s2_k1"), (-1, "s2m_k1")),
            "total at the defaults (scatters 2, K = 1)": comb((1, "s2_k1")),
            "broad_lobe cap_sampling (K = 1)": comb((c, "rough_s1_k1"), (-c, "rough_s1_kN")),
            "stratified total (scatters 2, K = 1)": comb((1, "strat_s2_k1")),
        }
    return terms


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/bench")
    ap.add_argument("--res", type=int, default=48)
    ap.add_argument("--spp", type=int, default=16)
    ap.add_argument("--cap-samples", type=int, default=16, help="K₂ of the decomposition")
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--rough-alpha", type=float, default=0.5)
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args(argv)
    if a.quick:  # 24²: at 16² the board has no pure silver or gold pixel
        a.res, a.spp, a.cap_samples, a.seeds = 24, 4, 4, 3
    log = lambda *m: print(*m, file=sys.stderr, flush=True)  # noqa: E731
    g = DeviceGeometry()
    basis = sub_basis(BasisPatterns.regular(g), CAPS)
    seeds = range(1, a.seeds + 1)
    runs = {}
    pcb = PCB()
    boards = {"": (pcb, "independent"), "strat_": (pcb, "multijitter"),
              "rough_": (PCB(PCBParams(silver_alpha=a.rough_alpha, gold_alpha=a.rough_alpha)),
                         "independent")}
    scenes = {}
    for tag, (board, sampler) in boards.items():
        scene = DeviceScene(board.mitsuba_shapes(), basis, geometry=g, resolution=a.res,
                            sampler=sampler)
        labels = scene.pixel_labels(board.shape_labels())
        scenes[tag] = (scene, labels)
        configs = {"rough_": [("s1_k1", 1, 1), ("s1_kN", 1, a.cap_samples)],
                   "strat_": [("s2_k1", 2, 1)],
                   "": [("s1_k1", 1, 1), ("s1_kN", 1, a.cap_samples),
                        ("s2_kN", 2, a.cap_samples), ("s3_kN", 3, a.cap_samples),
                        ("s2_k1", 2, 1), ("s2m_kN", 2, a.cap_samples), ("s2m_k1", 2, 1)]}[tag]
        for key, s, k in configs:
            spp = a.spp
            runs[tag + key] = render_config(scene, labels, spp=spp, cap_samples=k,
                                            scatters=s, seeds=seeds,
                                            objects=not key.startswith("s2m"))
            log(tag + key, runs[tag + key]["seconds_per_render"], "s",
                {c: round(x, 3) for c, x in runs[tag + key]["relative_variance"].items()})
    terms = decompose(runs, a.cap_samples)
    blocked = blocked_fraction(*scenes[""])
    for name in LABELS:
        b = blocked[name]
        terms[name]["shadow_ray blocked fraction"] = b
        terms[name]["shadow_ray Bernoulli (1 - v)/v"] = b / max(1 - b, 1e-12)
        # the efficiency 1/(V·t) of the stratified stream over the independent one at the
        # same spp (matched noise if both fall as 1/spp; benchmarks/device_sampler.py
        # measures it at matched noise)
        v0 = runs["s2_k1"]["relative_variance"][name] * runs["s2_k1"]["seconds_per_render"]
        v1 = (runs["strat_s2_k1"]["relative_variance"][name]
              * runs["strat_s2_k1"]["seconds_per_render"])
        terms[name]["stratified efficiency ratio 1/(V·t), same spp"] = v0 / v1
    result = {"what": __doc__.split("\n\n")[0], "resolution": a.res, "spp": a.spp,
              "cap_samples_K2": a.cap_samples, "seeds": a.seeds, "caps": CAPS,
              "rough_alpha": a.rough_alpha, "runs": runs, "terms": terms,
              "units": "relative variance per camera sample (noise of a render at spp "
                       "samples = sqrt(V / spp))",
              "seed_noise_note": f"each variance from {a.seeds} seeds per pixel (ddof 1), "
                                 "averaged over a class's pixels and the caps"}
    os.makedirs(a.out, exist_ok=True)
    write_json(os.path.join(a.out, "variance.json"), result)
    log(json.dumps(terms, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
