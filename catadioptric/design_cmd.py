"""``catadioptric design``: k projector patterns designed for a basis series' classes, the
camera and the number of captures, at a fixed total exposure
(:mod:`catadioptric.features.design`), written as the weights file ``render --patterns``
takes; beside them, FDA, the noise-aware FDA and uniform light at the same captures and
budget, by the paper's protocol (:func:`catadioptric.features.budget.budget_accuracy`)."""
from __future__ import annotations

import os
import sys

import numpy as np

from catadioptric.simulator.errors import InputError

from .outputs import table, versions
from .paths import check_output_file


def read_basis_series(path: str):
    """(X, y, G, labels, meta) of a labelled basis series: X the scored pixels' rows of G
    (n × m), y their labels."""
    from catadioptric.simulator.files.exr import read_series
    images, names, labels, meta = read_series(path)
    if (meta.get("patterns") or {}).get("kind") != "basis" or not names:
        raise InputError(f"--series {path}: not a basis series (render it with --patterns "
                         "basis:N)")
    if labels is None:
        raise InputError(f"--series {path} has no label channel: a design needs classes")
    G = images.reshape(len(names), -1).T.astype(np.float64)
    lab = np.asarray(labels).ravel()
    keep = lab >= 0
    X, y = G[keep], lab[keep]
    bad = int(np.sum(~np.isfinite(X)))
    if bad:
        raise InputError(f"--series {path}: {bad} non-finite pixel value(s) in the scored "
                         "pixels")
    if np.unique(y).size < 2:
        raise InputError(f"--series {path}: fewer than two labelled classes")
    return X, y, meta


def check_design_args(args, m: int | None = None):
    """One-line errors for impossible requests (with ``m``: what the series makes
    impossible), before any work."""
    k = args.captures
    if args.signed and k % 2:
        raise InputError(f"--captures {k} with --signed: ± pairs take two captures each "
                         "(an even number)")
    if m is not None and not args.signed and k > m:
        raise InputError(f"--captures {k}: at most the series' m = {m} basis images")


#: The camera a design assumes where neither a flag nor the scene file gives one.
DEFAULT_CAMERA = {"full_well": 1e4, "read_noise": 8.0, "adc_bits": 12}


def design_camera(args) -> tuple[dict, str]:
    """(full_well [e⁻], read_noise [e⁻], adc_bits) from the flags, else the scene file's
    [camera] (where it models a sensor: full_well > 0; its read_noise is in full-scale
    units, so × full_well), else :data:`DEFAULT_CAMERA`; and where they came from."""
    cam, source = dict(DEFAULT_CAMERA), "defaults"
    if args.scene is not None:
        from .config import load_scene_config
        c = load_scene_config(args.scene).camera
        if c.full_well > 0:
            cam = {"full_well": float(c.full_well),
                   "read_noise": float(c.read_noise * c.full_well),
                   "adc_bits": int(c.bit_depth)}
            source = f"the [camera] of {args.scene}"
        elif all(getattr(args, k) is None for k in cam):
            raise InputError(f"--scene {args.scene}: its [camera] is ideal (full_well = 0); "
                             "give the camera with --full-well, --read-noise and --adc-bits")
    given = {k: getattr(args, k) for k in cam if getattr(args, k) is not None}
    if given:
        cam.update(given)
        source = ("the flags" if len(given) == 3 else
                  f"the flags ({', '.join(sorted(given))}) and {source}")
    return cam, source


def design_projector(args):
    """(ProjectorModel, source): the flags', else the scene file's [projector], else
    :data:`catadioptric.features.budget.PROJECTOR` (8 bits, γ 2.2). The design takes the
    projector as linearised for its γ: a scene's ``true_gamma`` (a linearisation error,
    which stability's map (b) studies) is not designed for."""
    from catadioptric.features.budget import PROJECTOR
    from catadioptric.simulator.capture.camera import ProjectorModel
    proj, source = PROJECTOR, "defaults"
    if args.scene is not None:
        from .config import load_scene_config
        proj, source = load_scene_config(args.scene).projector, f"the [projector] of {args.scene}"
    bits = proj.bits if args.projector_bits is None else args.projector_bits
    gamma = proj.gamma if args.projector_gamma is None else args.projector_gamma
    if (bits, gamma) != (proj.bits, proj.gamma):
        source = f"the flags and {source}"
    return ProjectorModel(gamma=gamma, bits=bits), source


def check_no_dark(est) -> None:
    """A capture the design leaves dark (every weight 0: the criterion gains nothing from
    it) cannot be projected (``render`` refuses an all-zero row): one line naming it."""
    dark = [j + 1 for j in range(est.patterns_.shape[1]) if not est.patterns_[:, j].max() > 0]
    if dark:
        raise InputError(f"the design leaves capture(s) {dark} of {est.patterns_.shape[1]} "
                         "dark at this camera and budget: design fewer captures")


def cmd_design(args) -> int:
    from catadioptric.features.budget import budget_accuracy
    from catadioptric.features.design import CaptureNoise, PatternDesign, reference_radiance
    from catadioptric.simulator.capture.budget import Sensor
    from catadioptric.simulator.files.io import write_json

    out = check_output_file(args.out, suffix=".json", what="--out")
    check_design_args(args)
    cam, cam_source = design_camera(args)
    projector, projector_source = design_projector(args)
    sensor = Sensor(**cam)
    # the frames a capture needs depend on the budget alone (R_ref cancels): checked now
    CaptureNoise.at_budget(sensor, budget=args.budget, captures=args.captures, r_ref=1.0)
    X, y, meta = read_basis_series(args.series)
    check_design_args(args, X.shape[1])
    r_ref = reference_radiance(X)
    if not r_ref > 0:
        raise InputError(f"--series {args.series}: no light in the scored pixels")
    est = PatternDesign(captures=args.captures, signed=args.signed,
                        class_weight=args.class_weight, **cam,
                        budget=args.budget, r_ref=r_ref, projector=projector,
                        seed=args.seed).fit(X, y)
    # one row per capture: the pattern the projector shows (non-negative, so render keeps
    # it one capture); the features are the captures combined by ``combination``
    check_no_dark(est)
    W = est.patterns_.T  # k × m
    names = [f"design_{i + 1}" for i in range(W.shape[0])]
    evaluation = None
    if not args.no_evaluation:
        kw = dict(captures=args.captures, sensor=sensor, budget=args.budget, r_ref=r_ref,
                  projector=projector, n_splits=args.folds, seed=args.seed)
        methods = ["design_signed" if args.signed else "design", "fda", "fda_noise"]
        evaluation = {"protocol": (f"{args.folds}-fold stratified CV (seed {args.seed}); "
                                   "patterns designed or fitted on the training folds only; "
                                   "one noisy capture of every pattern at the budget, as "
                                   "the projector shows it"),
                      "methods": {}}
        for meth in methods:
            if meth.startswith("fda") and args.captures % 2:
                continue  # FDA projects ± pairs
            evaluation["methods"][meth] = budget_accuracy(X, y, X.sum(1), meth, **kw)
    classes = meta.get("classes")
    write_json(out, {
        "method": "design", "names": names, "weights": W.tolist(), "m": int(X.shape[1]),
        "basis": (meta.get("patterns") or {}).get("basis"),
        "series": os.path.abspath(args.series), "classes": classes,
        "captures": args.captures, "signed": bool(args.signed),
        "class_weight": args.class_weight,
        "camera": {"full_well_e": cam["full_well"], "read_noise_e": cam["read_noise"],
                   "adc_bits": cam["adc_bits"], "budget_t_fw": args.budget,
                   "source": cam_source,
                   "r_ref": r_ref, "r_ref_is": "99th percentile of the scored pixels under "
                                               "every cap at full output",
                   "noise_per_capture": {
                       "shot": est.noise_.shot, "read_per_frame": est.noise_.read,
                       "frames": [int(n) for n in est.noise_.frames((X @ est.patterns_).max(0))],
                       "is": "Var = shot·c + frames·read_per_frame per pixel of radiance c "
                             "(frames: the capture's brightest scored pixel's)"}},
        "projector": {"bits": projector.bits, "gamma": projector.gamma,
                      "source": projector_source,
                      "weights_are": "its levels (each weight (i/(2^bits − 1))^γ): what it "
                                     "shows, unchanged through it again"},
        "combination": est.combination_.tolist(),
        "combination_is": ("features = the k captures' images (the rows, in order; score "
                           "images of a rendered file: 'score') times this k × l matrix: the "
                           "± pairs (--signed) and the discriminant coordinates, whose "
                           "within-class covariance (capture noise included) is the identity"),
        "objective": est.objective_, "objective_per_start": est.starts_,
        "evaluation": evaluation, "seed": args.seed, "versions": versions()})
    if not args.quiet:
        print(f"designed for a camera from {cam_source} and a {projector.bits}-bit projector "
              f"(γ {projector.gamma:g}) from {projector_source}", file=sys.stderr)
        print(f"wrote {out}: {len(names)} designed capture pattern(s) over m = {X.shape[1]}"
              + (" (± pairs)" if args.signed else "") + f", {est.combination_.shape[1]} "
              f"feature(s) (noise-aware Fisher criterion {est.objective_:.4g})", file=sys.stderr)
        if evaluation:
            print(design_table(evaluation, classes, args.captures), file=sys.stderr)
    return 0


def design_table(evaluation: dict, classes, captures: int) -> str:
    from .outputs import BUDGET_HEADER, budget_rows
    return table(BUDGET_HEADER, budget_rows({"accuracy": {str(captures): evaluation["methods"]}},
                                            classes),
                 f"at the budget ({evaluation['protocol']})")


__all__ = ["cmd_design"]
