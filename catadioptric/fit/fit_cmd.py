"""``catadioptric fit``: patterns fitted from an illumination series (FDA, PCA, NMF, forward
selection over the basis), written as the weights file ``render --patterns`` takes, with
the classifiers an inspection line deploys (fitted on the series' own pixels) and, at a
stated ``--budget``, the capture model its captures are rendered and simulated with."""
from __future__ import annotations

import os
import sys

import numpy as np

from catadioptric.simulator.errors import InputError

from catadioptric.pipeline.inspection import series_render
from catadioptric.output.results import fit_lines, versions
from catadioptric.output.paths import check_output_file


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
    classes = meta.get("classes")
    info = {"weights": W.tolist(), "names": names_out, "classes": classes}
    capture = fit_capture_model(args, X, info, basis)
    if capture is not None:
        info["capture_model"] = capture
    report = None
    if labels is not None and np.unique(y).size >= 2:
        from catadioptric.features.evaluation import feature_report
        from catadioptric.simulator.optics.patterns import BasisPatterns

        from catadioptric.pipeline.inspection import recorded_classifier
        report = feature_report(X, y, est, classes=classes, seed=args.seed)
        info["classifier"] = recorded_classifier(X, y, info, BasisPatterns.from_dict(basis),
                                                 classes=classes, seed=args.seed)
    write_json(out, {"method": args.method, "components": int(W.shape[0]), **info,
                     "m": m, "basis": basis, "series": os.path.abspath(args.series),
                     "series_render": series_render(meta),
                     "evaluation": report, "parameters": est.get_params(),
                     "seed": args.seed, "versions": versions()})
    if not args.quiet:
        print(f"wrote {out}: {W.shape[0]} {args.method.upper()} pattern(s) over m = {m}"
              + (f", {len(capture['captures'])} captures at {args.budget:g} t_FW (frames "
                 f"{[c['frames'] for c in capture['captures']]})" if capture else ""),
              file=sys.stderr)
        print(fit_lines(report, names_out), file=sys.stderr)
    return 0


def fit_capture_model(args, X, info: dict, basis: dict):
    """``--budget``: the capture model of the weights' captures (each ± part, or each
    non-negative row scaled to the projector's full output, one capture; the budget split
    equally over them), for the camera and projector of the flags or ``--scene``
    (:mod:`catadioptric.pipeline.capture_settings`); None without ``--budget`` (ideal captures)."""
    given = [f for f in ("full_well", "read_noise", "adc_bits", "projector_bits",
                         "projector_gamma", "scene") if getattr(args, f, None) is not None]
    if args.budget is None:
        if given:
            raise InputError(f"--{given[0].replace('_', '-')}: the camera of a capture model; "
                             "give its total exposure with --budget")
        return None
    from catadioptric.features.design import CaptureNoise, reference_radiance
    from catadioptric.simulator.capture.budget import Sensor
    from catadioptric.simulator.optics.patterns import BasisPatterns

    from catadioptric.pipeline.capture_settings import capture_camera, capture_projector
    from catadioptric.pipeline.inspection import file_plan
    from catadioptric.pipeline.pattern_files import capture_model_record
    cam, cam_source = capture_camera(args)
    projector, projector_source = capture_projector(args)
    sensor = Sensor(**cam)
    P, _, parts = file_plan(info, BasisPatterns.from_dict(basis))
    r_ref = reference_radiance(X)
    CaptureNoise.at_budget(sensor, budget=args.budget, captures=len(parts), r_ref=r_ref)
    return capture_model_record(P, parts, X, sensor=sensor, budget=args.budget, r_ref=r_ref,
                                projector=projector,
                                sources={"sensor": cam_source, "projector": projector_source})


__all__ = ["cmd_fit"]
