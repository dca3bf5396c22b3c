"""How well ``catadioptric calibrate`` recovers a device built other than assumed:
``python -m benchmarks.calibration --out out/bench``.

The shipped calibration target (``scenes/calibration/target.toml``) on a device built with
the mirror's focal length 2 % long (51 mm for 50), its roughness α 0.25 for 0.2, the target
0.3 mm off F along x (and ``--tilt`` deg about x), the projector's γ 2.0 for the assumed 2.2.
Per trial (``--trials``): the bench's captures, the basis series and the uniform pattern
rendered through that device (one pass at spp 128, seed 7 + trial), written as 16-bit
levels with shot noise (the brightest pixel at 40 000 of 65 535, a black level of 800,
noise seed = trial), the ramp at levels 1/8 … 1; then the fit of
:mod:`catadioptric.pipeline.calibration` (renders at ``--spp`` 32, seed 1) and γ from the
ramp. Records each unknown's error per trial and the worst; the tests' tolerances are
stated from it. Writes ``OUT/calibration.json``.
"""
from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

LEVELS = (0.125, 0.25, 0.5, 1.0)
TRUE_GAMMA, ASSUMED_GAMMA = 2.0, 2.2


def truth(tilt: float) -> dict:
    return {"focal_length_mm": 51.0, "mirror_alpha": 0.25, "offset_x_mm": 0.3,
            "offset_y_mm": 0.0, "tilt_x_deg": tilt, "tilt_y_deg": 0.0}


def bench_captures(cfg, values: dict, *, seed: int, noise_seed: int):
    """The bench's captured basis series and ramp means (dark-subtracted, linear), as the
    worked example of docs/device.md makes them."""
    from catadioptric.pipeline.calibration import as_built
    from catadioptric.pipeline.renderers import Renderers
    from catadioptric.pipeline.series import DemoSettings
    from catadioptric.pipeline.setup import build_setup
    from catadioptric.simulator.capture.camera import ProjectorModel
    from catadioptric.simulator.optics.patterns import uniform_pattern
    built = as_built(cfg, values, gamma=TRUE_GAMMA)
    setup, settings = build_setup(built, rung="device"), DemoSettings.from_scene(built)
    caps = Renderers(setup, settings).series(seed, 128).render_basis().astype(np.float64)
    full = Renderers(setup, settings).pattern(seed, 4, spp=128).render_one(
        uniform_pattern()).astype(np.float64)
    rng = np.random.default_rng(noise_seed)
    scale, dark = 40000.0 / max(caps.max(), full.max()), 800.0

    def captured(img):
        levels = np.clip(np.round(rng.normal(img * scale + dark,
                                             np.sqrt(img * scale + dark))), 0, 65535)
        return (levels - dark) / scale
    projector = ProjectorModel(gamma=ASSUMED_GAMMA, true_gamma=TRUE_GAMMA)
    ramp = [captured(full * float(projector.emitted(v) / projector.emitted(1.0)))
            for v in LEVELS]
    scored = setup.labels >= 0
    return np.stack([captured(c) for c in caps]), [float(r[scored].mean()) for r in ramp]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/bench")
    ap.add_argument("--trials", type=int, default=4)
    ap.add_argument("--res", type=int, default=32)
    ap.add_argument("--spp", type=int, default=32)
    ap.add_argument("--tilt", type=float, default=1.0)
    a = ap.parse_args(argv)
    log = lambda *m: print(*m, file=sys.stderr, flush=True)  # noqa: E731
    from catadioptric.pipeline import calibration as cal
    from catadioptric.pipeline.request import configure
    from catadioptric.scenes import shipped_scene
    from catadioptric.simulator.files.io import write_json

    from .render_rates import machine
    cfg = configure(shipped_scene("calibration/target.toml")).replace(
        camera={"resolution": a.res})
    want = truth(a.tilt)
    trials = []
    for t in range(a.trials):
        t0 = time.perf_counter()
        C, ramp = bench_captures(cfg, want, seed=7 + t, noise_seed=t)
        g = cal.fit_gamma(LEVELS, ramp, gamma=ASSUMED_GAMMA)
        fit = cal.fit_device(C, cfg, unknowns=tuple(cal.UNKNOWNS), spp=a.spp, seed=1,
                             gamma=g["true_gamma"], log=log)
        err = {n: fit["values"][n] - want[n] for n in cal.UNKNOWNS}
        err["gamma"] = g["true_gamma"] - TRUE_GAMMA
        se = {**fit["se"], "gamma": g["se"]}
        trials.append({"error": err, "se": se, "renders": fit["renders"],
                       "seconds": time.perf_counter() - t0, "rms": [fit["rms_assumed"],
                                                                     fit["rms_fitted"]]})
        log(f"trial {t}: " + ", ".join(f"{n} {e:+.4f}" for n, e in err.items()))
    worst = {n: max(abs(tr["error"][n]) for tr in trials) for n in trials[0]["error"]}
    result = {"machine": machine(), "created": time.strftime("%Y-%m-%d"),
              "command": "python -m benchmarks.calibration --out out/bench",
              "settings": {**vars(a), "truth": want, "true_gamma": TRUE_GAMMA,
                           "assumed_gamma": ASSUMED_GAMMA, "levels": list(LEVELS)},
              "trials": trials, "worst_abs_error": worst}
    write_json(os.path.join(a.out, "calibration.json"), result)
    print(table(result))
    return 0


def table(result) -> str:
    names = list(result["worst_abs_error"])
    want = {**result["settings"]["truth"], "gamma": result["settings"]["true_gamma"]}
    lines = ["| unknown | truth | error per trial | worst abs. error | SE of the fit (a floor) |",
             "| --- | --- | --- | --- | --- |"]
    for n in names:
        errs = " / ".join(f"{tr['error'][n]:+.4f}" for tr in result["trials"])
        ses = " / ".join(f"{tr['se'][n]:.4f}" for tr in result["trials"])
        lines.append(f"| {n} | {want[n]:g} | {errs} | {result['worst_abs_error'][n]:.4f} | "
                     f"{ses} |")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
