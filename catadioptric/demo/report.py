"""The report: the paper's experiment in full (:mod:`catadioptric.demo.studies`) on the
demo's series, and a self-contained HTML report.

Builds on the demo: it reuses ``DIR/series.npz`` and ``DIR/demo_summary.json`` (any demo
without ``--scene``; with it, a demo of that scene at its own settings), runs the demo first
where there is none (:func:`catadioptric.demo.study.run_demo`), and refuses to replace a demo
made with other settings unless ``--rerun-demo``.
"""
from __future__ import annotations

import json
import os
import sys

import numpy as np

from catadioptric.simulator.files.io import write_json

from catadioptric.output import figures
from catadioptric.output import results as outputs
from catadioptric.pipeline.settings import SceneConfig
from catadioptric.demo.studies import ReportConfig, accuracy_curves, budget_study, check_claims, second_object
from catadioptric.demo.report_html import relight_data, write_report
from catadioptric.pipeline.optical_check import fit_patterns
from catadioptric.pipeline.series import DemoSettings
from catadioptric.output.progress import Timings
from catadioptric.pipeline.setup import build_setup


def load_demo(out: str, scene: str | None, *, quiet: bool, rerun: bool = False):
    """(summary, arrays) of the demo in ``out``; the demo is run first when there is none.
    A demo there made from other settings than ``scene`` (a scene file) at its own is
    refused in one line naming what differs, unless ``rerun`` (``--rerun-demo``): it is
    the user's result, and ``report`` without ``--scene`` reports on it as it is."""
    from catadioptric.pipeline.request import configure
    from catadioptric.demo.study import run_demo
    from catadioptric.pipeline.rung import resolve_rung
    path_npz = os.path.join(out, "series.npz")
    path_json = os.path.join(out, "demo_summary.json")
    wanted = None
    if scene is not None:  # on the rung the demo would render it (rung auto resolved)
        wanted = resolve_rung(configure(scene), quiet=True)[0]
    if os.path.isfile(path_npz) and os.path.isfile(path_json) and not rerun:
        with open(path_json, encoding="utf-8") as f:
            summary = json.load(f)
        if "scene_config" in summary:
            if wanted is None:
                return summary, dict(np.load(path_npz))
            diff = config_differences(summary["scene_config"],
                                      json.loads(json.dumps(wanted.to_dict())))
            if not diff:
                return summary, dict(np.load(path_npz))
            from catadioptric.simulator.errors import InputError
            raise InputError(
                f"--out {out} holds a demo made with other settings than --scene {scene} at "
                f"its own ({'; '.join(diff[:4])}{' …' if len(diff) > 4 else ''}): 'report "
                f"--out {out}' without --scene reports on that demo; --rerun-demo replaces it")
    cfg = wanted if wanted is not None else configure(None)
    summary = run_demo(out, cfg, quiet=quiet)
    return json.loads(json.dumps(summary, default=outputs_default)), dict(np.load(path_npz))


def config_differences(have: dict, want: dict) -> list[str]:
    """What differs between two recorded scene configurations, key by key
    (``[camera] resolution 48 → 96``), the object and the scene file."""
    from catadioptric.pipeline.settings import SECTIONS
    out = []
    for s in SECTIONS:
        a, b = have.get(s) or {}, want.get(s) or {}
        out += [f"[{s}] {k} {a.get(k)!r} → {b.get(k)!r}" for k in sorted(set(a) | set(b))
                if a.get(k) != b.get(k)]
    if have.get("object") != want.get("object"):
        out.append("the object")
    if have.get("scene_file") != want.get("scene_file"):
        out.append(f"scene file {have.get('scene_file')} → {want.get('scene_file')}")
    return out


def outputs_default(x):
    from catadioptric.simulator.files.io import _jsonable
    return _jsonable(x)


def run_report(out: str, *, scene: str | None = None, cfg: ReportConfig = ReportConfig(),
               stability: str | None = None, sweeps: str | None = None,
               quiet: bool = False, rerun_demo: bool = False,
               compare: tuple = ()) -> dict:
    """The full experiment on the demo in ``out`` (run first when missing) and
    ``out/report.html``; ``stability`` and ``sweeps``: folders of ``catadioptric stability``
    and of sweeps (``<folder>/*/results.json``) whose results the report includes."""
    from catadioptric.output.progress import Progress
    log = (lambda *a: None) if quiet else (lambda *a: print(*a, file=sys.stderr, flush=True))
    timings = Timings()
    with timings.stage("demo_or_reuse"):
        summary, data = load_demo(out, scene, quiet=quiet, rerun=rerun_demo)
    settings = DemoSettings(**summary["settings"])
    setup = build_setup(SceneConfig.from_dict(summary["scene_config"],
                                              f"{out}/demo_summary.json"), rung=summary["rung"])
    labels = data["labels"]
    if not np.array_equal(labels, setup.labels):
        raise RuntimeError("the demo's labels differ from the scene's: rerun the demo")
    series = data["series"]
    G = series.reshape(series.shape[0], -1).T
    X, y = G[setup.mask], setup.y
    uniform = data["uniform"].ravel()[setup.mask]
    n = y.size
    log(f"report: {outputs.scene_line(setup)}; {n} scored pixels")
    with timings.stage("cross_validation"), Progress(
            5, "cross-validating FDA, PCA, NMF, FS", unit="method", quiet=quiet) as bar:
        acc = accuracy_curves(X, y, uniform, setup.basis, settings, cfg,
                              log=lambda *a: bar.update())
    log(outputs.accuracy_table(acc, n=n, title="accuracy (k-means, cross-validated; keys: "
                                               "captured images)"))
    with timings.stage("budget_study"):
        log(f"patterns designed at a photon budget (captures "
            f"{', '.join(map(str, cfg.budget_captures))}) …")
        budget = budget_study(X, y, uniform, settings, cfg, classes=list(setup.classes))
    log(outputs.budget_table(budget, setup.classes))
    with timings.stage("second_object"):
        log("a second object of the same design …")
        cross = second_object(setup, X, y, uniform, settings, cfg,
                              design=budget["designs"]["2"], camera=budget["camera"],
                              log=log)
    log(outputs.accuracy_table(cross["accuracy"], n=cross["pixels"],
                               title="second object, inspected with the first one's patterns"))
    claims = check_claims(acc, n, summary["optical_vs_digital"], summary.get("optical_design"))
    demo_pairs = fit_patterns(X, y, setup.basis, settings).pairs  # the demo's FDA and PCA
    with timings.stage("figures"):
        figs = report_figures(out, setup, acc, cross, demo_pairs, n=n)
        figs["designed"] = figures.designed_patterns(
            os.path.join(out, "designed_patterns.png"),
            {k: np.array(d["patterns"]).T for k, d in budget["designs"].items()},
            setup.basis, _raster(setup), title=(
                "patterns designed at the budget (full well "
                f"{budget['camera']['full_well_e']:g} e⁻, read noise "
                f"{budget['camera']['read_noise_e']:g} e⁻, {budget['camera']['budget_t_fw']:g}"
                " t_FW)"))
    result = dict(summary)
    result.update(
        accuracy=acc,
        accuracy_se={k: {i: round(outputs.se(a, n), 4) for i, a in v.items()}
                     for k, v in acc.items()},
        cross_object=cross, claims=claims, report_config=cfg.__dict__, budget_study=budget,
        timings_s={**summary.get("timings_s", {}),
                   **{f"report_{k}": v for k, v in timings.items()}},
        accuracy_protocol=summary.get("accuracy_protocol", "") + (
            " NMF: components as one non-negative pattern each, scores G·w, fitted on a "
            f"{cfg.nmf_pixels}-pixel stratified subsample of each training fold. FS: greedy "
            "forward selection re-run inside every training fold (criterion: k-means accuracy "
            f"on a {cfg.fs_pixels}-pixel stratified subsample of the training fold). PCA and FS "
            "curves at l = 1..10, then every 5th feature."),
        report_figures=figs)
    extras = report_extras(out, setup, series, demo_pairs, stability, sweeps)
    extras["comparisons"] = read_comparisons(compare)
    result["report_sections"] = {k: bool(v) for k, v in extras.items() if k != "device_png"}
    result["relight_bytes"] = extras["relight"]["bytes_series"]
    write_json(os.path.join(out, "summary.json"), result)
    write_report(os.path.join(out, "report.html"), result, out, **extras)
    size = os.path.getsize(os.path.join(out, "report.html")) / 1e6
    log(f"wrote {out}/report.html ({size:.1f} MB)")
    for c in claims:
        log(f"  claim: {c['claim']}: {c['verdict']}")
    return result


def report_extras(out, setup, series, pairs, stability, sweeps) -> dict:
    """The relighting data (under the demo's pattern ``pairs``), the device drawing, and the
    stability and sweep results that exist."""
    from catadioptric.device.figures import device_drawing
    relight = relight_data(setup, series, pairs)
    device_png = os.path.join(out, "device.png")
    device_drawing(device_png, setup.geometry,
                   setup.cfg.optics)
    st, st_dir = None, None
    stability = stability if stability is not None else "out/stability"
    if os.path.isfile(os.path.join(stability, "stability.json")):
        with open(os.path.join(stability, "stability.json"), encoding="utf-8") as f:
            st, st_dir = json.load(f), stability
        if st.get("scene_file") != setup.cfg.scene_file:
            st, st_dir = None, None  # the maps of another scene: not this report's
    sw = []
    sweeps = sweeps if sweeps is not None else "out/sweeps"
    if os.path.isdir(sweeps):
        for name in sorted(os.listdir(sweeps)):
            f = os.path.join(sweeps, name, "results.json")
            if os.path.isfile(f):
                with open(f, encoding="utf-8") as fh:
                    sw.append((os.path.join(sweeps, name), json.load(fh)))
    return {"relight": relight, "stability": st, "stability_dir": st_dir, "sweeps": sw,
            "device_png": device_png}


def read_comparisons(folders) -> list:
    """(folder, compare.json) of each ``catadioptric compare`` folder named
    (:func:`catadioptric.pipeline.comparison.comparison_files`)."""
    from catadioptric.pipeline.comparison import comparison_files
    out = []
    for folder, path in zip(folders or (), comparison_files(folders)):
        with open(path, encoding="utf-8") as f:
            out.append((folder, json.load(f)))
    return out


def _raster(setup):
    from catadioptric.simulator.optics.patterns import ProjectorRaster
    return ProjectorRaster(setup.basis, setup.geometry, resolution=128, supersample=4)


def report_figures(out, setup, acc, cross, shown, *, n) -> dict:
    """The accuracy charts and the gallery of the demo's pattern pairs ``shown`` as
    projector images."""
    paths = {}
    fig, axes = figures.plt.subplots(1, 2, figsize=(13, 4.4))
    figures.accuracy_chart(None, acc, n=n, title="cross-validated, one object", ax=axes[0])
    figures.accuracy_chart(None, cross["accuracy"], n=cross["pixels"],
                           title="trained on the first object, inspecting a second (optical)",
                           ax=axes[1])
    paths["accuracy"] = figures.save_figure(fig, os.path.join(out, "accuracy_all.png"))
    raster = _raster(setup)
    fig, axes = figures.plt.subplots(1, len(shown), figsize=(2.6 * len(shown), 3.1),
                                     squeeze=False)
    for ax, pair in zip(axes[0], shown):
        ax.imshow(figures.pattern_rgb(pair, raster))
        ax.set_title(pair.name, fontsize=9)
        ax.set_xticks([])
        ax.set_yticks([])
    fig.legend(handles=figures.PATTERN_KEY, loc="lower center", ncol=2, fontsize=8)
    fig.suptitle("the demo's patterns as projector images through Φ")
    paths["patterns"] = figures.save_figure(fig, os.path.join(out, "patterns_projector.png"))
    return paths


__all__ = ["run_report", "ReportConfig"]
