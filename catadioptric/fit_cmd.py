"""``catadioptric fit`` and ``score``: patterns fitted from an illumination series (FDA,
PCA, NMF over the basis), and score images from series rendered under them."""
from __future__ import annotations

import os
import sys

import numpy as np

from catadioptric.simulator.errors import InputError

from .outputs import versions
from .paths import check_output_dir, check_output_file


# ---------------------------------------------------------------------------------------
# fit and score
# ---------------------------------------------------------------------------------------
def cmd_fit(args) -> int:
    """Fit FDA/PCA/NMF/FS on a rendered basis series; write the weights (k × m) as JSON
    that ``render --patterns`` takes."""
    from catadioptric.features import FDA, NMF, PCA
    from catadioptric.features.selection import ForwardSelection
    from catadioptric.simulator.files.exr import read_series
    from catadioptric.simulator.files.io import write_json

    out = check_output_file(args.out, suffix=".json", what="--out")
    images, names, labels, meta = read_series(args.series)
    basis = (meta.get("patterns") or {}).get("basis")
    if (meta.get("patterns") or {}).get("kind") != "basis" or not names:
        raise InputError(f"--series {args.series}: not a basis series (render it with "
                         "--patterns basis:N)")
    G = images.reshape(len(names), -1).T.astype(np.float64)
    need_labels = args.method in ("fda", "fs")
    if labels is None and need_labels:
        raise InputError(f"--series {args.series} has no label channel; {args.method} "
                         "needs labels")
    lab = labels.ravel() if labels is not None else np.zeros(G.shape[0], int)
    mask = lab >= 0
    X, y = G[mask], lab[mask]
    if need_labels and np.unique(y).size < 2:
        raise InputError(f"--series {args.series}: fewer than two labelled classes")
    m = G.shape[1]
    l = args.components
    if args.method == "fda":
        est = FDA(n_components=l, shrinkage=args.shrinkage,
                  class_weight=args.class_weight).fit(X, y)
    elif args.method == "pca":
        est = PCA(n_components=l or 3).fit(X)
    elif args.method == "nmf":
        est = NMF(n_components=l or 3).fit(X)
    else:
        est = ForwardSelection(n_features=l or 4, random_state=args.seed).fit(X, y)
    W = est.loadings_.T
    prefix = {"fda": "fda_", "pca": "pca_", "nmf": "nmf_", "fs": "fs_"}[args.method]
    names_out = [f"{prefix}{k + 1}" for k in range(W.shape[0])]
    report = None
    if labels is not None and np.unique(y).size >= 2:
        from catadioptric.features.evaluation import feature_report
        report = feature_report(X, y, est, classes=meta.get("classes"), seed=args.seed)
    write_json(out, {"method": args.method, "components": int(W.shape[0]),
                     "names": names_out, "weights": W.tolist(), "m": m, "basis": basis,
                     "series": os.path.abspath(args.series),
                     "classes": meta.get("classes"), "evaluation": report,
                     "parameters": est.get_params(), "versions": versions()})
    if not args.quiet:
        print(f"wrote {out}: {W.shape[0]} {args.method.upper()} pattern(s) over m = {m}",
              file=sys.stderr)
        print(fit_lines(report, names_out), file=sys.stderr)
    return 0


def fit_lines(report, names) -> str:
    """The console's account of a fit: accuracy and recall, and each pattern's sides."""
    if report is None:
        return "no labelled classes in the series: no accuracy to report"
    from .outputs import table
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


def score_images(images, names, meta) -> tuple[np.ndarray, list[str]]:
    """Score images of a rendered weights file: s·g(L) for a non-negative row, s⁺g(L⁺) −
    s⁻g(L⁻) for a ± pair (eqs. 14–16)."""
    info = meta.get("patterns") or {}
    if info.get("kind") != "weights" or not info.get("rows"):
        raise InputError("not a rendered weights file (render it with --patterns w.json)")
    by_name = dict(zip(names, images))
    scores, out_names = [], []
    for row in info["rows"]:
        missing = [p for p in row["parts"] if p not in by_name]
        if missing:
            raise InputError(f"channels {missing} of pattern {row['name']!r} are missing")
        if row["kind"] == "single":
            s = row["scale"] * by_name[row["parts"][0]]
        else:
            s = 0.0
            for part in row["parts"]:
                sign, scale = ((1.0, row["scale_pos"]) if part.endswith("+")
                               else (-1.0, row["scale_neg"]))
                s = s + sign * scale * by_name[part]
        scores.append(np.asarray(s, np.float32))
        out_names.append(row["name"])
    return np.stack(scores), out_names


def cmd_score(args) -> int:
    """A rendered pattern file → score images: ``DIR/scores.exr`` and one PNG per score."""
    from catadioptric.simulator.files.exr import read_series, write_series

    from . import figures
    out = check_output_dir(args.out, what="--out")
    images, names, labels, meta = read_series(args.series)
    scores, score_names = score_images(images, names, meta)
    field = meta.get("scene", {}).get("field_mm", 18.0)
    write_series(os.path.join(out, "scores.exr"), scores, score_names, labels=labels,
                 metadata={"format": "catadioptric score images 1", "source": os.path.abspath(
                     args.series), "rows": meta["patterns"]["rows"], "units":
                     "score [W/(sr·m²)], relative", "versions": versions()})
    classes = meta.get("classes")
    for s, n in zip(scores, score_names):
        figures.labelled_score(os.path.join(out, f"{n}.png"), s, labels, classes,
                               field_mm=field, title=f"score {n}")
    report = score_report(scores, labels, classes)
    if report is not None:
        from catadioptric.simulator.files.io import write_json
        write_json(os.path.join(out, "scores.json"), report)
    if not args.quiet:
        print(f"wrote {os.path.join(out, 'scores.exr')} and {len(scores)} PNGs"
              + (" and scores.json" if report is not None else ""), file=sys.stderr)
        if report is not None:
            print(fit_lines(report, score_names), file=sys.stderr)
    return 0


def score_report(scores, labels, classes):
    """With the series' label channel: how well the captured scores separate the classes
    (cross-validated k-means and linear classifier on the score images themselves, and the
    class means of each score); None without labels."""
    if labels is None:
        return None
    from catadioptric.features.evaluation import feature_report
    lab = np.asarray(labels).ravel()
    keep = lab >= 0
    if np.unique(lab[keep]).size < 2:
        return None
    Z = np.stack([s.ravel() for s in scores], 1)[keep]
    return feature_report(Z, lab[keep], None, classes=classes)


__all__ = ["cmd_fit", "cmd_score"]
