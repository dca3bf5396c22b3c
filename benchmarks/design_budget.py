"""Patterns designed at a photon budget against the other methods, at equal captures and
equal total exposure (``catadioptric design``; :mod:`catadioptric.features.budget`).

For each scene (``--scenes``, default the five of ``scenes/suite/``): the basis series (one
pass, the scene file's series_spp) and the uniform image (per pattern) on the rung ``auto``
picks, rendered once and kept in ``OUT/series_<scene>.npz``; then for k ∈ ``--captures``
(2, 4) and full well ∈ ``--full-well`` (10³, 10⁴, 10⁵ e⁻) at ``--read-noise`` (8 e⁻),
12-bit ADC and ``--budget`` (60 t_FW, as ``stability``: the basis series' 60 frames), the
patterns shown by :data:`catadioptric.features.budget.PROJECTOR` (8 bits, γ 2.2), every
method of :data:`catadioptric.features.budget.METHODS` by the paper's protocol (10-fold CV,
patterns fitted or designed on the training folds only, one noisy capture of every pattern
per fold; R_ref the 99th percentile of the uniform image, as ``stability``), k-means and a
linear classifier, per-class recall; the ceiling: a linear classifier on the m noiseless
basis images. Writes ``OUT/design_budget.json`` and prints the README's table; run with
``python -m benchmarks.design_budget --out out/bench`` (``--delta 25`` for the basis with
full band coverage).
"""
from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

SUITE = ("two_paints", "brushed_aluminium", "scratched_part", "pcb", "gerber_board")


def render_scene(name: str, out: str, *, delta: float | None, log) -> dict:
    """X (scored pixels × m), y, u (uniform), classes, rung of a suite scene, cached."""
    tag = f"series_{name}" + (f"_d{delta:g}" if delta else "") + ".npz"
    path = os.path.join(out, tag)
    if os.path.exists(path):
        d = np.load(path, allow_pickle=False)
        return {k: d[k] for k in d.files}
    from catadioptric.pipeline.request import configure
    from catadioptric.pipeline.rung import resolve_rung
    from catadioptric.simulator.files.io import write_npz
    from catadioptric.simulator.optics.patterns import uniform_pattern
    from catadioptric.pipeline.series import DemoSettings
    from catadioptric.pipeline.renderers import Renderers
    from catadioptric.pipeline.setup import build_setup
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    cfg = configure(os.path.join(root, "scenes", "suite", f"{name}.toml"), delta=delta)
    cfg, choice = resolve_rung(cfg, quiet=True)
    s = DemoSettings.from_scene(cfg)
    setup = build_setup(cfg)
    rr = Renderers(setup, s)
    t0 = time.perf_counter()
    G = rr.series(s.seed, s.series_spp).render_basis()
    U = rr.pattern(s.seed, s.emitter_samples).render_one(uniform_pattern())
    log(f"{name}: rendered on the {setup.rung} rung in {time.perf_counter() - t0:.0f} s")
    m = setup.mask
    res = {"X": G.reshape(G.shape[0], -1).T[m].astype(np.float64), "y": setup.y,
           "u": U.ravel()[m].astype(np.float64), "classes": np.array(setup.classes),
           "rung": np.array(setup.rung)}
    write_npz(path, **res)  # atomically
    return res


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/bench")
    ap.add_argument("--scenes", default=",".join(SUITE))
    ap.add_argument("--captures", default="2,4")
    ap.add_argument("--full-well", default="1e3,1e4,1e5")
    ap.add_argument("--read-noise", type=float, default=8.0)
    ap.add_argument("--budget", type=float, default=60.0)
    ap.add_argument("--delta", type=float, default=None)
    ap.add_argument("--folds", type=int, default=10)
    ap.add_argument("--jobs", type=int, default=2)
    a = ap.parse_args(argv)
    log = lambda *m: print(*m, file=sys.stderr, flush=True)  # noqa: E731
    os.makedirs(a.out, exist_ok=True)
    from joblib import Parallel, delayed

    from catadioptric.features.budget import METHODS, PROJECTOR, budget_accuracy
    from catadioptric.features.evaluation import cross_validated_predictions
    from catadioptric.simulator.capture.budget import Sensor
    from catadioptric.simulator.files.io import write_json
    ks = [int(v) for v in a.captures.split(",")]
    fws = [float(v) for v in a.full_well.split(",")]
    result = {"settings": {**vars(a), "methods": list(METHODS), "adc_bits": 12,
                           "projector_bits": PROJECTOR.bits, "projector_gamma": PROJECTOR.gamma,
                           "r_ref": "99th percentile of the uniform image"}, "scenes": {}}
    for name in a.scenes.split(","):
        d = render_scene(name, a.out, delta=a.delta, log=log)
        X, y, u = d["X"], d["y"], d["u"]
        r_ref = float(np.percentile(u, 99))
        ceiling = float(np.mean(cross_validated_predictions(
            X, y, lambda A, b: (lambda Z: Z), n_splits=a.folds, classifier="linear") == y))
        tasks = [(k, fw, meth) for k in ks for fw in fws for meth in METHODS]
        t0 = time.perf_counter()
        rows = Parallel(n_jobs=a.jobs, backend="loky")(delayed(budget_accuracy)(
            X, y, u, meth, captures=k, budget=a.budget, r_ref=r_ref, n_splits=a.folds,
            projector=PROJECTOR,
            sensor=Sensor(full_well=fw, read_noise=a.read_noise, adc_bits=12))
            for k, fw, meth in tasks)
        log(f"{name}: {len(tasks)} evaluations in {time.perf_counter() - t0:.0f} s")
        res = {}
        for (k, fw, meth), r in zip(tasks, rows):
            res.setdefault(str(k), {}).setdefault(f"{fw:g}", {})[meth] = r
        result["scenes"][name] = {"rung": str(d["rung"]), "classes": d["classes"].tolist(),
                                  "pixels": int(y.size), "ceiling_linear_noiseless": ceiling,
                                  "r_ref": r_ref, "results": res}
        write_json(os.path.join(a.out, "design_budget" + (f"_d{a.delta:g}" if a.delta else "")
                                + ".json"), result)
    print(table(result))
    return 0


def table(result) -> str:
    from catadioptric.features.budget import METHODS
    lines = ["| scene | k | full well | " + " | ".join(METHODS) + " | ceiling |",
             "| --- | --- | --- | " + " | ".join("---" for _ in METHODS) + " | --- |"]
    for name, sc in result["scenes"].items():
        for k, by_fw in sc["results"].items():
            for fw, by_m in by_fw.items():
                best = max(r["kmeans"] for r in by_m.values())
                cells = []
                for meth in METHODS:
                    v = by_m[meth]["kmeans"]
                    cells.append(f"**{v:.3f}**" if v == best else f"{v:.3f}")
                lines.append(f"| {name} | {k} | {fw} | " + " | ".join(cells)
                             + f" | {sc['ceiling_linear_noiseless']:.3f} |")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
