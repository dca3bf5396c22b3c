"""Feature images as ``score`` and ``inspect`` write them: the EXR of the features, a PNG per
feature, and with labels the report (JSON) and a segmentation PNG per classifier; and the
console's table of that report."""
from __future__ import annotations

import os

import numpy as np

from catadioptric.output.results import fit_lines, table, versions


def write_feature_images(out, F, fnames, labels, meta, report, *, source, extra: dict,
                  segmentation: bool = True, name: str = "scores") -> list[str]:
    """``name``.exr (the feature images), a PNG per feature, with labels ``name``.json (the
    report) and a segmentation PNG per recorded classifier."""
    from catadioptric.simulator.files.exr import write_series
    from catadioptric.simulator.files.io import write_json

    from catadioptric.output import figures
    os.makedirs(out, exist_ok=True)
    field = meta.get("scene", {}).get("field_mm") or (meta.get("scene_config") or {}).get(
        "camera", {}).get("field_mm", 18.0)
    classes = meta.get("classes")
    write_series(os.path.join(out, f"{name}.exr"), np.asarray(F, np.float32), fnames,
                 labels=labels, metadata={"format": "catadioptric feature images 1",
                                          "source": os.path.abspath(source), **extra,
                                          "units": "features of radiance [W/(sr·m²)], "
                                                   "relative", "versions": versions()})
    written = [f"{name}.exr"]
    for f, n in zip(F, fnames):
        figures.labelled_score(os.path.join(out, f"{n}.png"), f, labels, classes,
                               field_mm=field, title=f"feature {n}")
        written.append(f"{n}.png")
    if report is None:
        return written
    seg = report.pop("segmentation", None) if isinstance(report, dict) else None
    if seg and segmentation:
        for clf, img in seg.items():
            acc = report["accuracy"][clf]
            p = f"segmentation_{clf}.png"
            figures.segmentation(os.path.join(out, p), img, labels, classes, field_mm=field,
                                 title=f"{clf} (recorded): {acc['value']:.3f} ± {acc['se']:.3f}")
            written.append(p)
    write_json(os.path.join(out, f"{name}.json"), {**report, "versions": versions()})
    written.append(f"{name}.json")
    return written


def report_lines(report: dict) -> str:
    """The console's table: per classifier accuracy and per-class recall (± SE) and the
    pixels they are shares of."""
    if report.get("refit"):
        return fit_lines(report, [f"feature {i + 1}" for i in range(len(report["sides"]))])
    classes = list(report["pixels_per_class"])
    rows = [[clf, f"{a['value']:.4f} ± {a['se']:.4f}",
             *(f"{report['recall'][clf][c]['value']:.4f} ± {report['recall'][clf][c]['se']:.4f}"
               for c in classes)] for clf, a in report["accuracy"].items()]
    head = ["classifier", f"accuracy ({report['pixels']} px)",
            *(f"recall {c} ({report['pixels_per_class'][c]} px)" for c in classes)]
    return table(head, rows, "the weights' recorded classifiers (no refitting), ± 1 SE")
