"""The demo's study: the vertical slice on any scene (default: the built-in PCB), on the
distant rung or through the device:

basis patterns → illumination series G (eq. 9) → FDA/PCA loadings → ± pattern pairs
rendered optically → optical vs image-space scores (noise-derived bound) → k-means accuracy
by cross-validation → ``summary.json``, ``series.npz`` and figures.
"""
from __future__ import annotations

import dataclasses
import os
import sys

import numpy as np

from catadioptric.simulator.errors import InputError

from catadioptric.output import results as outputs
from catadioptric.pipeline.settings import SceneConfig
from catadioptric.output.progress import Progress
from catadioptric.pipeline.series import DemoSettings, render_series
from catadioptric.pipeline.renderers import Renderers
from catadioptric.output.progress import Timings
from catadioptric.pipeline.setup import build_setup, check_classes
from catadioptric.pipeline.optical_check import check_design, compare_design, compare_optical, fit_patterns, render_design, render_optical
from catadioptric.pipeline.accuracy import demo_accuracy, demo_recall, fda_segmentation, gap_to_distant, image_counts


def _log(msg, quiet):
    if not quiet:
        print(msg, file=sys.stderr, flush=True)


def run_demo(out: str, cfg: SceneConfig, settings: DemoSettings = DemoSettings(), *,
             quiet: bool = False, sources: dict | None = None,
             rung_choice: dict | None = None) -> dict:
    """Run the slice on the scene ``cfg`` (:func:`catadioptric.pipeline.settings.load_scene_config`);
    write ``out/summary.json``, ``out/demo_summary.json`` (the report's input),
    ``out/series.npz`` and PNG figures. The rung is the scene's ``[render] rung``
    (``auto`` is resolved here, saying what it chose, unless the caller has resolved it and
    passes its ``rung_choice``). ``sources``: where each sample count came from
    (:meth:`DemoSettings.sources`; default: from ``cfg`` alone). Returns the summary."""
    from catadioptric.pipeline.rung import resolve_rung
    if cfg.render.rung == "auto":
        cfg, rung_choice = resolve_rung(cfg, quiet=quiet)
    s = settings
    sources = sources or DemoSettings.sources(cfg)
    _log("samples per pixel: " + ", ".join(
        f"{k} {getattr(s, k)} ({sources[k]})" for k in sources), quiet)
    timings = Timings()
    with timings.stage("build_scene"):
        setup = build_setup(cfg)
        check_classes(setup)
        if setup.rung in ("local", "collimated"):
            raise InputError(f"the demo runs on the distant or device rung, not {setup.rung!r}")
        rr = Renderers(setup, s)
    counts = setup.pixel_counts()
    _log(f"scene: {outputs.scene_line(setup)}; {counts['scored']} scored pixels "
         f"({', '.join(f'{c}: {n}' for c, n in counts['per_class'].items())})", quiet)

    with timings.stage("render_series"), Progress(
            3, "rendering the series (uniform, 2 × one pass)", unit="render",
            quiet=quiet) as bar:
        series = render_series(rr, progress=bar.update)
    X, y = series.G[setup.mask], setup.y
    with timings.stage("fit_features"):
        patterns = fit_patterns(X, y, setup.basis, s)
    n_parts = sum(p.n_images for p in patterns.pairs)
    with timings.stage("render_optical"), Progress(
            2 * n_parts, "rendering the ± patterns (2 seeds)", unit="render",
            quiet=quiet) as bar:
        opt_a, opt_b, optical_desc = render_optical(rr, patterns.pairs, progress=bar.update)
    loadings = {p.name: p.weights for p in patterns.pairs}
    check = compare_optical(patterns.pairs, opt_a, opt_b, series, loadings, setup.mask)
    with timings.stage("design_optical"):
        _log("designing 2 captures at the budget for the optical check of designs …", quiet)
        design, design_eval = check_design(X, y, series.uniform.ravel()[setup.mask], setup, s)
        design_check = None
        if design is None:
            _log("the design leaves a capture dark on this scene: no design to check", quiet)
        else:
            with Progress(2 * len(design["names"]), "rendering the design's captures "
                          "(2 seeds)", unit="render", quiet=quiet) as bar:
                des_a, des_b, _ = render_design(rr, design, progress=bar.update)
            design_check = compare_design(design, des_a, des_b, series, setup,
                                          evaluation=design_eval, seed=s.seed)
    _log(outputs.optical_table(check, design_check), quiet)

    with timings.stage("cross_validation"):
        accuracy = demo_accuracy(X, y, series.uniform.ravel()[setup.mask], patterns, s)
        recall = demo_recall(X, y, series.uniform.ravel()[setup.mask], setup.classes, s)
    _log(outputs.accuracy_table(accuracy, n=y.size), quiet)
    _log(outputs.recall_table(recall, setup.pixel_counts()), quiet)

    optical = 0.5 * (opt_a + opt_b)
    with timings.stage("figures"):
        from catadioptric.output import figures
        predicted = fda_segmentation(setup, optical[:len(patterns.fda_pairs)], s.seed)
        figs = figures.demo_figures(out, setup, series, patterns, optical, predicted)
    gap = None
    if setup.rung == "device":
        with timings.stage("distant_series"):
            gap = gap_to_distant(setup, series, patterns, s)
        n_fda = image_counts(patterns.fda_pairs)[-1]
        gap["accuracy_fda_all"]["device"] = accuracy["fda"].get(str(n_fda))
        _log(f"device vs distant series: relative RMS {gap['series_relative_rms']:.4f}; FDA "
             f"accuracy device {gap['accuracy_fda_all']['device']} / distant "
             f"{gap['accuracy_fda_all']['distant']}", quiet)
    timings["total"] = round(sum(timings.values()), 3)
    summary = {
        **setup.describe(),
        "optical_vs_digital": check,
        "optical_check_passed": all(v["passed"] for v in check.values())
        and (design_check is None or design_check["passed"]),
        "optical_design": design_check,
        "accuracy": accuracy,
        "recall": recall,
        "accuracy_protocol": outputs.ACCURACY_PROTOCOL.format(
            folds=s.n_splits, k=len(setup.classes)),
        "gap_to_distant": gap,
        "rung_choice": rung_choice,
        "timings_s": dict(timings),
        "fda_eigenvalues": patterns.fda.eigenvalues_.tolist(),
        "pca_explained_variance_ratio": patterns.pca.explained_variance_ratio_.tolist(),
        "settings": dataclasses.asdict(s),
        "settings_source": sources,
        "scene_config": cfg.to_dict(),
        "render": {**series.describe, "optical": optical_desc},
        "figures": figs,
        "versions": outputs.versions(),
    }
    if design is None and os.path.isfile(os.path.join(out, "design.json")):
        os.remove(os.path.join(out, "design.json"))  # an earlier run's, not this one's
    if design is not None:
        outputs.write_weights(os.path.join(out, "design.json"), design, basis=setup.basis,
                              note="the demo's design check: 'render --patterns' and "
                                   "'inspect --weights' take it")
    outputs.write_demo(out, summary, series=series, labels=setup.labels,
                       fda_optical=optical[:len(patterns.fda_pairs)],
                       pca_optical=optical[len(patterns.fda_pairs):])
    _log(f"wrote {os.path.join(out, 'summary.json')} ({timings['total']:.0f} s)", quiet)
    return summary


__all__ = ["run_demo", "DemoSettings", "np"]
