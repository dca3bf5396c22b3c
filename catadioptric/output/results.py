"""What the commands write and print: summaries, tables for the console, the weights
files and the demo's files. Computation lives in :mod:`catadioptric.pipeline`; this module
only formats and writes."""
from __future__ import annotations

import math
import os
import sys

import numpy as np

from catadioptric.simulator.files.io import write_json, write_npz

ACCURACY_PROTOCOL = (
    "{folds}-fold stratified cross-validation over the scored pixels (one class, not mixed, "
    "not background); FDA/PCA fitted on the training folds only; k-means (k = {k}) fitted "
    "on the training scores, clusters matched to labels by the Hungarian algorithm on the "
    "training fold; keys are numbers of captured images (a ± pair counts as two). Inside the "
    "folds the test scores are image-space G·W, which stands in for optical captures where "
    "the optical = image-space check passed (optical_vs_digital).")


def versions() -> dict:
    """Versions of the packages behind a result (read from the installed distributions'
    metadata: no package is imported for it)."""
    from importlib import metadata

    from catadioptric.simulator import __version__
    from catadioptric.simulator.runtime import dr, mi

    def dist(name):
        try:
            return metadata.version(name)
        except metadata.PackageNotFoundError:
            return "?"
    return {"catadioptric": __version__, "mitsuba": mi.__version__, "drjit": dr.__version__,
            "variant": mi.variant(), "numpy": np.__version__, "scipy": dist("scipy"),
            "scikit-learn": dist("scikit-learn"), "trimesh": dist("trimesh"),
            "OpenEXR": dist("OpenEXR"), "python": sys.version.split()[0]}


def se(acc: float, n: int) -> float:
    """Standard error of an accuracy over n pixels (binomial, Agresti–Coull:
    :func:`catadioptric.features.evaluation.binomial_se`)."""
    from catadioptric.features.evaluation import binomial_se
    return binomial_se(acc, n)


def fmt_deg(x: float) -> str:
    return f"{x:.4g}°"


def scene_line(setup) -> str:
    c = setup.cfg.camera
    obj = setup.obj.describe().get("kind", "object")
    return (f"{obj} ({len(setup.classes)} classes: {', '.join(setup.classes)}), "
            f"{c.resolution}² px over {c.field_mm:g} mm, m = {setup.basis.m} caps of "
            f"δ = {fmt_deg(math.degrees(setup.basis.delta))}, {setup.rung} rung")


def table(header: list[str], rows: list[list], title: str = "") -> str:
    """A plain-text table (left-aligned first column, right-aligned others)."""
    cells = [[str(h) for h in header]] + [[str(v) for v in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(header))]
    lines = []
    for k, r in enumerate(cells):
        lines.append("  ".join(v.ljust(widths[i]) if i == 0 else v.rjust(widths[i])
                               for i, v in enumerate(r)))
        if k == 0:
            lines.append("  ".join("-" * w for w in widths))
    return (title + "\n" if title else "") + "\n".join(lines)


def fit_lines(report, names) -> str:
    """The console's account of a fit: accuracy and recall, and each pattern's sides."""
    if report is None:
        return "no labelled classes in the series: no accuracy to report"
    acc, rec = report["accuracy"], report["recall"]
    classes = list(rec["kmeans"])
    rows = [[clf, f"{acc[clf]:.4f}", *(f"{rec[clf][c]:.4f}" for c in classes)]
            for clf in acc]
    lines = [table(["classifier", "accuracy", *(f"recall {c}" for c in classes)], rows,
                   f"cross-validated ({report['protocol']})")]
    for n, sd in zip(names, report["sides"]):
        lines.append(f"{n}: + side {sd['positive']}, − side {sd['negative']} (class means "
                     + ", ".join(f"{c} {v:.4g}" for c, v in sd["class_means"].items()) + ")")
    return "\n".join(lines)


def named_recall(recall: dict, classes) -> dict:
    """Per-class recall keyed by class name (``classes``: label → name; None: the label as
    a string) instead of label."""
    return {(str(classes[int(k)]) if classes else str(k)): v for k, v in recall.items()}


def budget_rows(study: dict, classes, pixels: int | None = None) -> list[list[str]]:
    """Rows (captures allowed, method, captured, k-means, linear, recall per class) of a
    budget study (:func:`catadioptric.demo.studies.budget_study`; ``{"accuracy": {k: {method:
    budget_accuracy's result}}}``); ``classes`` None: the labels' numbers; recall keyed by
    label or by class name. ``pixels``: the accuracies' ± 1 SE over that many pixels."""
    def name(c):
        return classes[int(c)] if classes and str(c).lstrip("-").isdigit() else c

    def acc(a):
        return f"{a:.4f}" + (f" ± {se(a, pixels):.4f}" if pixels else "")
    rows = []
    for k, by_method in study["accuracy"].items():
        for meth, r in by_method.items():
            rec = ", ".join(f"{name(c)} {v:.3f}" for c, v in r["recall"].items())
            rows.append([k, meth, str(r["captures"]), acc(r["kmeans"]), acc(r["linear"]),
                         rec])
    return rows


BUDGET_HEADER = ["captures allowed", "method", "captured", "k-means", "linear",
                 "recall (k-means)"]


def budget_table(study: dict, classes) -> str:
    cam = study["camera"]
    return table(BUDGET_HEADER, budget_rows(study, classes),
                 f"at a photon budget (full well {cam['full_well_e']:g} e⁻, read noise "
                 f"{cam['read_noise_e']:g} e⁻, {cam['budget_t_fw']:g} t_FW in all)")


def accuracy_table(acc: dict, *, n: int, title: str = "accuracy (k-means, cross-validated)"
                   ) -> str:
    rows = []
    for method, curve in acc.items():
        for images in sorted(curve, key=int):
            a = curve[images]
            rows.append([method, images, f"{a:.4f} ± {se(a, n):.4f}"])
    return table(["method", "images captured", "accuracy ± SE"], rows, title)


def recall_rows(recall: dict, counts: dict) -> tuple[list, list]:
    """Header and rows of per-class recall ± binomial SE (n = the class's scored pixels),
    one column per method: for the console table and the report's."""
    rows = [[cls, counts[cls]] + [f"{recall[m][cls]:.4f} ± {se(recall[m][cls], counts[cls]):.4f}"
                                  for m in recall] for cls in counts]
    return ["class", "pixels", *[f"recall, {m}" for m in recall]], rows


def recall_table(recall: dict, pixels: dict) -> str:
    return table(*recall_rows(recall, pixels["per_class"]),
                 "per-class recall (k-means, cross-validated)")


def optical_table(check: dict, design: dict | None = None) -> str:
    """Optical against image-space, per feature (FDA, PCA) and, with ``design``
    (:func:`catadioptric.pipeline.optical_check.compare_design`), per designed capture (captured with its
    capture model) and the recorded classifiers' accuracy through the device."""
    rows = [[k, f"{v['relative_rms']:.4f}", f"{v['bound']:.4f}",
             "yes" if v["passed"] else "NO"] for k, v in check.items()]
    if design:
        rows += [[f"{k} (capture)", f"{v['relative_rms']:.4f}", f"{v['bound']:.4f}",
                  "yes" if v["passed"] else "NO"] for k, v in design["captures"].items()]
    out = table(["feature", "relative RMS", "noise bound", "within noise"], rows,
                "optical vs image-space scores")
    if design:
        lines = []
        for clf, a in design["accuracy"].items():
            m = a["matched"]
            lines.append(
                f"design, {clf}: through the device {m['optical']['value']:.4f}, from G·p "
                f"{m['digital']['value']:.4f} at the same noise (difference "
                f"{m['difference']:+.4f} ± {m['difference_se']:.4f}, McNemar p "
                f"{m['p_value']:.3g}: " + ("agree" if m["agree"] else "DIFFER") + ")"
                + f"; the renders alone {a['optical']['value']:.4f}, its evaluation "
                f"{a['evaluation']['value']:.4f} ± {a['evaluation']['se']:.4f} ("
                + ("within" if a["within_1_se"] else "not within") + " 1 SE)")
        if design.get("render_noise_dominates"):
            ratios = ", ".join(f"{r:.3g}" for r in design["render_to_capture_noise"]
                               if r is not None)
            lines.append(f"note: the renders' own noise is {ratios} × the capture noise in "
                         "the features (variance): through the device the renders decide, "
                         "not the camera; render with more samples, or design for that "
                         "error (--relative-error)")
        out += "\n" + "\n".join(lines)
    return out


def write_weights(path: str, info: dict, *, basis, note: str) -> None:
    """A weights file (as ``design`` writes it) of a design's content ``info``
    (:func:`catadioptric.pipeline.inspection.design_weights`) over ``basis``."""
    write_json(path, {"method": "design", **info, "m": int(basis.m), "basis": basis.to_dict(),
                      "note": note, "versions": versions()})


def write_demo(out: str, summary: dict, *, series, labels, fda_optical, pca_optical) -> None:
    """``summary.json``, ``demo_summary.json`` (the report's input: the demo's own summary,
    never a report's) and ``series.npz`` (both half-spp series, uniform, labels, scores)."""
    os.makedirs(out, exist_ok=True)
    write_npz(os.path.join(out, "series.npz"), series=series.images, series_a=series.a,
              series_b=series.b, uniform=series.uniform, labels=labels,
              fda_optical=fda_optical, pca_optical=pca_optical,
              classes=np.array(summary["classes"]))
    write_json(os.path.join(out, "demo_summary.json"), summary)
    write_json(os.path.join(out, "summary.json"), summary)
