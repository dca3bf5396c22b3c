"""Designs across instances of a part, and for its rarest class, judged on instances they
never saw, through the device: ``python -m benchmarks.design_instances --out out/bench``.

For each scene (``--scenes``: the brushed part, the PCB, the scratched part of
``scenes/suite/``; or ``brushed_aluminium+spread,pcb+spread``: the brushed part and the PCB
with a spread of their materials from part to part, :data:`SPREADS`, which ``make bench``
writes to ``--results design_instances_spread.json``) on the rung ``auto`` picks, at ``--res`` (48²): the basis series (one
pass, the scene file's series_spp) and the uniform image of ``--train`` instances (the
scene's object and ``another(1)`` … : other variation seeds, another part from
production) and of two held-out ones (``another(101)``, ``another(102)``), each rendered
once and kept in ``OUT/instances/<scene>_<k>.npz``. Then, at ``--captures`` (2, 4), full
well 10⁴ e⁻, read noise 8 e⁻, 12-bit ADC, 60 t_FW and the 8-bit projector of
:data:`catadioptric.features.budget.PROJECTOR`, every variant of :data:`VARIANTS` is
fitted on the training instances and judged on the held-out ones
(:func:`catadioptric.features.budget.holdout_accuracy`): its patterns *rendered through the
device* on each held-out instance (one render per pattern at the samples of the scene's
± patterns, ``optical_spp`` and ``optical_emitter_samples``)
and captured once with the capture noise, k-means and the linear classifier fitted on the
training instances' noisy captures (and, for the scratched part, the linear classifier
with the dent's recall floor 0.9: :data:`RECALL_FLOOR`). Beside each: the same judged on the held-out
instances' G·p (image space), whose difference from the rendered route is the optical
check's. Writes ``OUT/design_instances.json`` and prints the README's table.
"""
from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

SCENES = ("brushed_aluminium", "pcb", "scratched_part")
#: ``<scene>+spread``: the scene with its materials' spread from part to part
#: (:func:`catadioptric.scenes.materials.part_scales`): each part's mean α (and the PCB
#: mask's mean albedo) drawn anew; the scene files state none
SPREADS = {"brushed_aluminium": {"part_alpha_log_std": 0.2},
           "pcb": {"part_alpha_log_std": 0.2, "part_albedo_rel_std": 0.1}}
#: name → (method of :mod:`catadioptric.features.budget`, the design's options, whether it
#: sees every training instance or the first only); ``design/one``: the design of today,
#: on the first instance alone; ``relative``: designed for an error of the captures that is
#: not the camera's (``relative_error``; the per-pattern renders' own noise here)
VARIANTS = {
    "uniform": ("uniform", None, True),
    "fda": ("fda", None, True),
    "fda_noise": ("fda_noise", None, True),
    "design/one": ("design", {}, False),
    "design/one, relative 1 %": ("design", {"relative_error": 0.01}, False),
    "design/one, relative 5 %": ("design", {"relative_error": 0.05}, False),
    "design/one, relative 20 %": ("design", {"relative_error": 0.2}, False),
    "design/pooled": ("design", {"instances": "pooled"}, True),
    "design/nuisance": ("design", {"instances": "nuisance"}, True),
    "design/mean": ("design", {"instances": "mean"}, True),
    "design/worst": ("design", {"instances": "worst"}, True),
    "design/nuisance+worst_pair": ("design", {"instances": "nuisance",
                                              "objective": "worst_pair"}, True),
    "design/nuisance, relative 20 %": ("design", {"instances": "nuisance",
                                                  "relative_error": 0.2}, True),
    "design_signed/balanced_logistic": ("design_signed", {"objective": "balanced_logistic"},
                                        True),
}
HELD_OUT = (101, 102)
#: scene → (class, floor): the recall floor of the linear classifier reported beside the
#: others (``linear_floor``: the rare defect's miss rate bounded on the training pixels)
RECALL_FLOOR = {"scratched_part": ("dent", 0.9)}


def with_spread(cfg, spread: dict):
    """The scene ``cfg`` whose every object (or built-in board) has ``spread`` added to its
    variation."""
    import dataclasses
    if cfg.object["kind"] == "pcb":
        return cfg.replace_object(**spread)
    objects = [{**o, "variation": {**o["variation"], **spread}} for o in cfg.object["objects"]]
    return dataclasses.replace(cfg, object={**cfg.object, "objects": objects})


def scene_setup(name: str, res: int):
    from catadioptric.pipeline.request import configure
    from catadioptric.pipeline.rung import resolve_rung
    from catadioptric.pipeline.series import DemoSettings
    from catadioptric.pipeline.setup import build_setup
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    base, _, spread = name.partition("+")
    cfg = configure(os.path.join(root, "scenes", "suite", f"{base}.toml"))
    if spread:
        cfg = with_spread(cfg, SPREADS[base])
    cfg = cfg.replace(camera={"resolution": res})
    cfg, _ = resolve_rung(cfg, quiet=True)
    return build_setup(cfg), DemoSettings.from_scene(cfg)


def instance(setup, settings, k: int, path: str, log) -> dict:
    """X, y, u of instance k (0: the scene's own object), rendered once and cached."""
    if os.path.exists(path):
        d = np.load(path, allow_pickle=False)
        return {key: d[key] for key in d.files}
    from catadioptric.pipeline.renderers import Renderers
    from catadioptric.pipeline.setup import build_setup
    from catadioptric.simulator.files.io import write_npz
    from catadioptric.simulator.optics.patterns import uniform_pattern
    obj = setup.obj if k == 0 else setup.obj.another(k)
    s = build_setup(setup.cfg, rung=setup.rung, obj=obj)
    rr = Renderers(s, settings)
    t0 = time.perf_counter()
    G = rr.series(settings.seed + k, settings.series_spp).render_basis()
    U = rr.pattern(settings.seed + k, settings.emitter_samples).render_one(uniform_pattern())
    m = s.mask
    res = {"X": G.reshape(G.shape[0], -1).T[m].astype(np.float64), "y": s.y,
           "u": U.ravel()[m].astype(np.float64)}
    log(f"  instance {k}: rendered in {time.perf_counter() - t0:.0f} s")
    write_npz(path, **res)  # atomically
    return res


def rendered_captures(setup, settings, ks, seed: int):
    """captured_held for :func:`holdout_accuracy`: the held-out instances' captures under
    patterns P (m × k), each pattern rendered through the device on each instance."""
    from catadioptric.pipeline.renderers import Renderers
    from catadioptric.pipeline.setup import build_setup
    from catadioptric.simulator.optics.patterns import Pattern
    setups = [build_setup(setup.cfg, rung=setup.rung, obj=setup.obj.another(k)) for k in ks]

    def captured(P):
        rows = []
        for s in setups:
            caps = [Pattern(f"p{j + 1}", P[:, j]) for j in range(P.shape[1])
                    if np.any(P[:, j])]
            C = Renderers(s, settings).pattern(seed, settings.optical_emitter_samples,
                                               spp=settings.optical_spp).render(caps)
            C = C.reshape(len(caps), -1)[:, s.mask].T
            full = np.zeros((C.shape[0], P.shape[1]))
            full[:, [j for j in range(P.shape[1]) if np.any(P[:, j])]] = C
            rows.append(full)
        return np.vstack(rows)
    return captured


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/bench")
    ap.add_argument("--scenes", default=",".join(SCENES))
    ap.add_argument("--res", type=int, default=48)
    ap.add_argument("--train", type=int, default=4, help="training instances")
    ap.add_argument("--captures", default="2,4")
    ap.add_argument("--variants", default=";".join(VARIANTS), help="';'-separated")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--results", default="design_instances.json", help="file name in OUT")
    a = ap.parse_args(argv)
    log = lambda *m: print(*m, file=sys.stderr, flush=True)  # noqa: E731
    from catadioptric.features.budget import PROJECTOR, holdout_accuracy
    from catadioptric.simulator.capture.budget import Sensor
    from catadioptric.simulator.files.io import write_json

    from .render_rates import machine
    os.makedirs(os.path.join(a.out, "instances"), exist_ok=True)
    sensor = Sensor(full_well=1e4, read_noise=8.0, adc_bits=12)
    result = {"machine": machine(), "created": time.strftime("%Y-%m-%d"),
              "command": "python -m benchmarks.design_instances --out out/bench"
              + ("" if a.scenes == ",".join(SCENES) else f" --scenes {a.scenes} --results "
                 f"{a.results}"),
              "settings": {**vars(a), "full_well": 1e4, "read_noise": 8.0, "adc_bits": 12,
                           "budget": 60.0, "held_out": list(HELD_OUT),
                           "projector_bits": PROJECTOR.bits,
                           "projector_gamma": PROJECTOR.gamma}, "scenes": {}}
    for name in a.scenes.split(","):
        t0 = time.perf_counter()
        setup, settings = scene_setup(name, a.res)
        log(f"{name}: the {setup.rung} rung at {a.res}²")
        inst = [instance(setup, settings, k, os.path.join(
            a.out, "instances", f"{name}_{a.res}_{k}.npz"), log)
            for k in list(range(a.train)) + list(HELD_OUT)]
        train, held = inst[:a.train], inst[a.train:]
        X = np.vstack([d["X"] for d in train])
        y = np.concatenate([d["y"] for d in train])
        u = np.concatenate([d["u"] for d in train])
        groups = np.concatenate([np.full(d["y"].size, i) for i, d in enumerate(train)])
        hX = (np.vstack([d["X"] for d in held]), np.concatenate([d["y"] for d in held]),
              np.concatenate([d["u"] for d in held]))
        r_ref = float(np.percentile(u, 99))
        rendered = rendered_captures(setup, settings, HELD_OUT, settings.seed + 500)
        floor = RECALL_FLOOR.get(name.partition("+")[0])
        floor = None if floor is None else (list(setup.classes).index(floor[0]), floor[1])
        res = {}
        for k in (int(v) for v in a.captures.split(",")):
            for vname in a.variants.split(";"):
                method, options, every = VARIANTS[vname]
                sel = slice(None) if every else groups == 0
                kw = dict(captures=k, sensor=sensor, budget=60.0, r_ref=r_ref,
                          projector=PROJECTOR, seed=a.seed,
                          groups=groups[sel] if every and options is not None else None,
                          design_options=options, recall_floor=floor)
                t1 = time.perf_counter()
                r = holdout_accuracy(X[sel], y[sel], u[sel], hX, method,
                                     captured_held=rendered, **kw)
                r.pop("patterns", None)
                r.pop("combination", None)
                # uniform light's held-out capture is the rendered uniform image itself
                out = {"device": {k_: v for k_, v in r.items() if k_ != "image_space"},
                       "image_space": r.get("image_space", r)}
                res.setdefault(str(k), {})[vname] = out
                d = out["device"]
                log(f"  k={k} {vname}: k-means {d['kmeans']['accuracy']:.3f}, linear "
                    f"{d['linear']['accuracy']:.3f} (image space "
                    f"{out['image_space']['kmeans']['accuracy']:.3f}); "
                    f"{time.perf_counter() - t1:.0f} s")
        result["scenes"][name] = {"rung": setup.rung, "classes": list(setup.classes),
                                  "train_pixels": int(y.size), "held_out_pixels":
                                  int(hX[1].size), "results": res,
                                  "seconds": time.perf_counter() - t0}
        write_json(os.path.join(a.out, a.results), result)
    print(table(result))
    return 0


def table(result) -> str:
    lines = ["| scene | k | variant | k-means (device) | linear (device) | k-means (G·p) | "
             "recall per class, k-means (device) | recall per class, linear (device) | "
             "recall per class, linear balanced (device) | recall per class, linear with the "
             "recall floor (device) |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for name, sc in result["scenes"].items():
        cls = sc["classes"]
        for k, by_v in sc["results"].items():
            for vname, out in by_v.items():
                d = out["device"]

                def rec(r):
                    return " / ".join(f"{r[str(i)] if str(i) in r else r[i]:.2f}"
                                      for i in range(len(cls)))
                lines.append(
                    f"| {name} | {k} | {vname} | {d['kmeans']['accuracy']:.3f} ± "
                    f"{d['kmeans']['se']:.3f} | {d['linear']['accuracy']:.3f} | "
                    f"{out['image_space']['kmeans']['accuracy']:.3f} | "
                    f"{rec(d['kmeans']['recall'])} | {rec(d['linear']['recall'])} | "
                    + (f"{rec(d['linear_balanced']['recall'])} |"
                       if "linear_balanced" in d else "— |")
                    + (f" {rec(d['linear_floor']['recall'])} |"
                       if "linear_floor" in d else " — |"))
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
