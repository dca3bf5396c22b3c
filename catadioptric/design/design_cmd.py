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

from catadioptric.pipeline.capture_settings import capture_camera, capture_projector
from catadioptric.pipeline.inspection import captured_by_a_camera, series_render
from catadioptric.output.results import named_recall, table, versions
from catadioptric.output.paths import check_output_file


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


def read_instances(paths, flag: str = "--series", like: tuple | None = None):
    """(X, y, groups, meta, records) of one or several labelled basis series of the same
    basis and classes (instances of the part): their scored pixels stacked, the index of
    the series of every row, the first series' metadata and each file's provenance (path,
    SHA-256, pixels). ``like`` = (path, metadata): every series must also match that one's
    basis and classes (held-out series against the design's)."""
    from catadioptric.pipeline.captured import _sha256
    parts = []
    for p in paths:
        X, y, meta = read_basis_series(p)
        if parts or like is not None:
            first, meta0 = like if like is not None else (paths[0], parts[0][2])
            if meta["patterns"]["basis"] != meta0["patterns"]["basis"]:
                raise InputError(f"{flag} {p}: rendered with another basis than {first}")
            if meta.get("classes") != meta0.get("classes"):
                raise InputError(f"{flag} {p}: its classes {meta.get('classes')} differ "
                                 f"from {first}'s {meta0.get('classes')}")
        parts.append((X, y, meta))
    X = np.vstack([q[0] for q in parts])
    y = np.concatenate([q[1] for q in parts])
    groups = np.concatenate([np.full(q[1].size, i) for i, q in enumerate(parts)])
    records = [{"path": os.path.abspath(p), "sha256": _sha256(p), "pixels": int(q[1].size)}
               for p, q in zip(paths, parts)]
    return X, y, groups, parts[0][2], records


def design_camera(args):
    """The camera designed for (:func:`capture_camera`); for a scene's instances
    (``--train-instances``) whose camera is ideal (full_well 0: the rendered series), the
    flags or the defaults, as for ``--series``."""
    if args.scene is not None and args.train_instances:
        import argparse

        from catadioptric.pipeline.settings import load_scene_config
        if not load_scene_config(args.scene).camera.full_well > 0:
            return capture_camera(argparse.Namespace(**{**vars(args), "scene": None}))
    return capture_camera(args)


def recall_floor_of(spec, classes, y):
    """``--recall-floor CLASS=F`` → (label, F), CLASS a class name (or label) of the
    series; None without it."""
    if spec is None:
        return None
    name, sep, value = str(spec).partition("=")
    try:
        floor = float(value)
    except ValueError:
        floor = float("nan")
    if not sep or not 0 < floor < 1:
        raise InputError(f"--recall-floor {spec}: expected CLASS=F with 0 < F < 1")
    names = [str(c) for c in (classes or [])]
    if name in names:
        return names.index(name), floor
    if name.lstrip("-").isdigit() and int(name) in set(np.unique(y).tolist()):
        return int(name), floor
    raise InputError(f"--recall-floor {spec}: no class {name!r} (the series' classes: "
                     f"{names or sorted(set(np.unique(y).tolist()))})")


def say_to(args):
    return (lambda *a: None) if args.quiet else (lambda *a: print(*a, file=sys.stderr,
                                                                  flush=True))


def design_inputs(args, out: str, *, say) -> tuple:
    """(series, holdout series) paths: ``--series`` and ``--holdout`` as given, or with
    ``--scene`` the instances it renders (:func:`catadioptric.pipeline.instances.
    instance_series`, cached)."""
    scene_flags = [f for f, v in (("--holdout-instances", args.holdout_instances),
                                  ("--res", args.res),
                                  ("--instances-cache", args.instances_cache)) if v]
    if not args.train_instances:
        if not args.series:
            raise InputError("give --series (basis series files), or --scene with "
                             "--train-instances")
        if scene_flags:
            raise InputError(f"{', '.join(scene_flags)} go with --train-instances")
        return args.series, args.holdout
    if args.series or args.holdout:
        raise InputError("--train-instances renders the instances itself: not with --series "
                         "or --holdout")
    if args.scene is None:
        raise InputError("--train-instances: the instances of which --scene?")
    from catadioptric.pipeline.instances import HOLDOUT_FROM, instance_series
    from catadioptric.pipeline.request import scene_config
    cfg = scene_config(args)
    cache = args.instances_cache or os.path.splitext(out)[0] + ".instances"
    say(f"the instances of {args.scene} (cache {cache}) …")
    train = instance_series(cfg, range(args.train_instances), cache=cache, log=say)
    held = instance_series(cfg, [HOLDOUT_FROM + j for j in range(args.holdout_instances)],
                           cache=cache, log=say) if args.holdout_instances else None
    return train, held


def check_design_args(args, m: int | None = None):
    """One-line errors for impossible requests (with ``m``: what the series makes
    impossible), before any work."""
    k = args.captures
    if args.signed and k % 2:
        raise InputError(f"--captures {k} with --signed: ± pairs take two captures each "
                         "(an even number)")
    if m is not None and not args.signed and k > m:
        raise InputError(f"--captures {k}: at most the series' m = {m} basis images")


def check_no_dark(est) -> None:
    """A capture the design leaves dark (every weight 0: the criterion gains nothing from
    it) cannot be projected (``render`` refuses an all-zero row): one line naming it."""
    dark = [j + 1 for j in range(est.patterns_.shape[1]) if not est.patterns_[:, j].max() > 0]
    if dark:
        raise InputError(f"the design leaves capture(s) {dark} of {est.patterns_.shape[1]} "
                         "dark at this camera and budget: design fewer captures")


def cmd_design(args) -> int:
    from catadioptric.features.budget import budget_accuracy
    from catadioptric.features.design import CaptureNoise, reference_radiance
    from catadioptric.simulator.capture.budget import Sensor
    from catadioptric.simulator.files.io import write_json
    from catadioptric.simulator.optics.patterns import BasisPatterns

    from catadioptric.pipeline.inspection import design_weights

    out = check_output_file(args.out, suffix=".json", what="--out")
    check_design_args(args)
    cam, cam_source = design_camera(args)
    projector, projector_source = capture_projector(args)
    sensor = Sensor(**cam)
    # the frames a capture needs depend on the budget alone (R_ref cancels): checked now
    CaptureNoise.at_budget(sensor, budget=args.budget, captures=args.captures, r_ref=1.0)
    say = say_to(args)
    args.series, args.holdout = design_inputs(args, out, say=say)
    X, y, groups, meta, instances = read_instances(args.series)
    several = len(instances) > 1
    held = None
    if args.holdout:
        held = read_instances(args.holdout, "--holdout", like=(args.series[0], meta))
    check_design_args(args, X.shape[1])
    floor = recall_floor_of(args.recall_floor, meta.get("classes"), y)
    options = {"objective": args.objective, "relative_error": args.relative_error}
    if several:
        options.update(instances=args.instances, instance_weight=args.instance_weight)
    basis = BasisPatterns.from_dict(meta["patterns"]["basis"])
    r_ref = reference_radiance(X)
    if not r_ref > 0:
        raise InputError(f"--series {args.series}: no light in the scored pixels")
    say(f"designing {args.captures} capture(s) for a camera of full well "
        f"{cam['full_well']:g} e⁻, read noise {cam['read_noise']:g} e⁻, {cam['adc_bits']}-bit "
        f"ADC ({cam_source}), a {projector.bits}-bit projector (γ {projector.gamma:g}, "
        f"{projector_source}), {args.budget:g} t_FW in all …")
    check = optical_check_wanted(args, meta)  # decided (and refused) before the work
    est, info = design_weights(X, y, basis, captures=args.captures, signed=args.signed,
                               class_weight=args.class_weight, sensor=sensor,
                               budget=args.budget, r_ref=r_ref, projector=projector,
                               seed=args.seed, classes=meta.get("classes"),
                               sources={"sensor": cam_source, "projector": projector_source},
                               groups=groups if several else None, design_options=options,
                               recall_floor=floor)
    check_no_dark(est)
    info["relative_error"] = args.relative_error  # the error designed for (the check's too)
    names, classes = info["names"], info["classes"]
    record = info["capture_model"]
    evaluation = None
    if not args.no_evaluation:
        kw = dict(captures=args.captures, sensor=sensor, budget=args.budget, r_ref=r_ref,
                  projector=projector, n_splits=args.folds, seed=args.seed,
                  groups=groups if several else None, relative=args.relative_error)
        methods = ["design_signed" if args.signed else "design", "fda", "fda_noise"]
        evaluation = {"protocol": (f"{args.folds}-fold stratified CV (seed {args.seed}); "
                                   "patterns designed or fitted on the training folds only; "
                                   "one noisy capture of every pattern at the budget, as "
                                   "the projector shows it"),
                      "pixels": int(y.size), "methods": {}}
        for meth in methods:
            if meth.startswith("fda") and args.captures % 2:
                continue  # FDA projects ± pairs
            say(f"  evaluating {meth} ({args.folds} folds) …")
            r = budget_accuracy(X, y, X.sum(1), meth, **kw, design_options=(
                options if meth.startswith("design") else None))
            r["recall"] = named_recall(r["recall"], classes)
            r["recall_linear"] = named_recall(r["recall_linear"], classes)
            r["recall_linear_balanced"] = named_recall(r["recall_linear_balanced"], classes)
            evaluation["methods"][meth] = r
    holdout = None
    if held is not None:
        holdout = holdout_evaluation(X, y, groups if several else None, held, args,
                                     sensor=sensor, r_ref=r_ref, projector=projector,
                                     options=options, classes=classes, say=say,
                                     recall_floor=floor)
    optical = None
    if check:
        say("the optical check: the designed captures rendered through the device …")
        ev = (evaluation or {}).get("methods", {}).get(
            "design_signed" if args.signed else "design")
        optical = optical_check_of(args.series[0], meta, info, evaluation=ev,
                                   seed=args.seed, quiet=args.quiet)
    write_json(out, {
        "method": "design", **info, "optical_check": optical, "m": int(X.shape[1]), "basis": basis.to_dict(),
        "series": os.path.abspath(args.series[0]), "series_render": series_render(meta),
        "instances": {"design": instances, "holdout": None if held is None else held[4],
                      "criterion": args.instances if several else "one instance",
                      "instance_weight": (args.instance_weight
                                          if several and args.instances == "nuisance"
                                          else None),
                      "per_instance_objective": est.per_instance_},
        "objective_kind": args.objective, "holdout": holdout,
        "captures": args.captures, "signed": bool(args.signed),
        "class_weight": args.class_weight,
        "design_noise": {"shot": est.noise_.shot, "read_per_frame": est.noise_.read,
                         "is": "Var = shot·c + frames·read_per_frame per pixel of radiance "
                               "c (frames: the capture's brightest scored pixel's)"},
        "combination_is": ("features = the k captures' images (the rows, in order, as "
                           "rendered: 'score' and 'inspect' apply it) times this k × l "
                           "matrix: the ± pairs (--signed) and the discriminant "
                           "coordinates, whose within-class covariance (capture noise "
                           "included) is the identity"),
        "objective": est.objective_, "objective_per_start": est.starts_,
        "evaluation": evaluation, "seed": args.seed, "versions": versions()})
    if not args.quiet:
        frames = [c["frames"] for c in record["captures"]]
        print(f"wrote {out}: {len(names)} designed capture pattern(s) over m = {X.shape[1]}"
              + (" (± pairs)" if args.signed else "") + f", {est.combination_.shape[1]} "
              f"feature(s) (noise-aware Fisher criterion {est.objective_:.4g}); each capture "
              f"{args.budget / args.captures:g} t_FW in {frames} frame(s)", file=sys.stderr)
        if evaluation:
            print(design_table(evaluation, classes, args.captures), file=sys.stderr)
        if holdout:
            print(holdout_table(holdout, classes), file=sys.stderr)
        if optical:
            from catadioptric.output.results import optical_table
            print(optical_table({}, optical), file=sys.stderr)
    if optical and not optical["passed"]:
        print(f"catadioptric: the optical check of {out} did not pass (see above)",
              file=sys.stderr)
        return 1
    return 0


#: ``--check-optical auto``: on for series of at most this many pixels (48² renders its
#: checks in seconds).
CHECK_OPTICAL_PIXELS = 64 * 64


def optical_check_wanted(args, meta) -> bool:
    """``--check-optical``: on, off, or auto (on below :data:`CHECK_OPTICAL_PIXELS`, for a
    one-pass series of an ideal camera, which the check can render again)."""
    mode = getattr(args, "check_optical", "auto")
    if mode == "off":
        return False
    problem = None
    if meta.get("method") != "one-pass":
        problem = f"the series was rendered {meta.get('method')!r}, not in one pass"
    elif captured_by_a_camera(meta):
        problem = "the series was captured by a noisy camera"
    elif "scene_config" not in meta or "rung" not in meta:
        problem = "the series records no scene"
    else:
        from catadioptric.pipeline.settings import SceneConfig
        try:
            SceneConfig.from_dict(meta["scene_config"], "the series' scene")
        except InputError as e:
            problem = f"its recorded scene cannot be rebuilt ({e})"
    if mode == "on" and problem:
        raise InputError(f"--check-optical: {problem}; the check renders the series again "
                         "(one pass, ideal camera)")
    if problem:
        return False
    res = (meta.get("scene_config") or {}).get("camera", {}).get("resolution", 0)
    return mode == "on" or res * res <= CHECK_OPTICAL_PIXELS


def optical_check_of(path: str, meta: dict, info: dict, *, evaluation, seed: int,
                     quiet: bool) -> dict:
    """The optical check of a design (:func:`catadioptric.pipeline.optical_check.compare_design`) on the
    scene its series records: the series' second half rendered again (another seed, the
    same samples), the designed captures rendered twice at the scene's ± pattern samples.
    ``evaluation``: the design's cross-validated accuracy (None: its recorded classifier's
    own, ``classifier.training``)."""
    from catadioptric.simulator.files.exr import read_series

    from catadioptric.pipeline.settings import SceneConfig
    from catadioptric.output.progress import Progress
    from catadioptric.pipeline.renderers import SECOND_SEED, Renderers
    from catadioptric.pipeline.series import DemoSettings, Series
    from catadioptric.pipeline.setup import build_setup
    from catadioptric.pipeline.optical_check import compare_design, render_design
    cfg = SceneConfig.from_dict(meta["scene_config"], f"the scene of {path}")
    setup = build_setup(cfg, rung=meta["rung"])
    images, _, labels, _ = read_series(path)
    if labels is None or not np.array_equal(labels, setup.labels):
        raise InputError(f"--check-optical: the labels of {path} differ from its scene's: "
                         "render the series again")
    rr = Renderers(setup, DemoSettings.from_scene(cfg, seed=int(meta.get("seed", 0))))
    with Progress(1 + 2 * len(info["names"]), "rendering the check", unit="render",
                  quiet=quiet) as bar:
        b = rr.series(int(meta.get("seed", 0)) + SECOND_SEED, int(meta["spp"])).render_basis()
        bar.update()
        A, B, desc = render_design(rr, info, progress=bar.update)
    if evaluation is None:
        evaluation = {k: v["value"] for k, v in info["classifier"]["training"]["accuracy"].items()}
    r = compare_design(info, A, B, Series(images.astype(np.float64), b, None, {}), setup,
                       evaluation=evaluation, seed=seed)
    r["renders"] = {"series_second_half": {"spp": int(meta["spp"]),
                                           "seed": int(meta.get("seed", 0)) + SECOND_SEED},
                    "captures": desc}
    return r


def holdout_evaluation(X, y, groups, held, args, *, sensor, r_ref, projector, options,
                       classes, say, recall_floor=None) -> dict:
    """Every method fitted on the design's instances and judged on the held-out ones
    (:func:`catadioptric.features.budget.holdout_accuracy`): k-means and the linear
    classifier, accuracy ± SE and recall per class."""
    from catadioptric.features.budget import holdout_accuracy
    from catadioptric.output.results import named_recall
    hX, hy, _, _, records = held
    methods = ["design_signed" if args.signed else "design", "fda", "fda_noise", "uniform"]
    out = {"series": records, "pixels": int(hy.size),
           "protocol": ("patterns and classifiers fitted on every pixel of the design's "
                        "series; one noisy capture of every pattern of both at the budget, "
                        f"as the projector shows it (noise seed {args.seed}); the held-out "
                        "captures are G·p of their series (render them through the device "
                        "for the optical route: benchmarks/design_instances.py); SE "
                        "binomial over the held-out pixels"), "methods": {}}
    for meth in methods:
        if meth.startswith("fda") and args.captures % 2:
            continue
        say(f"  held-out instances: {meth} …")
        r = holdout_accuracy(X, y, X.sum(1), (hX, hy, hX.sum(1)), meth,
                             captures=args.captures, sensor=sensor, budget=args.budget,
                             r_ref=r_ref, projector=projector, seed=args.seed,
                             groups=groups, relative=args.relative_error,
                             recall_floor=recall_floor,
                             design_options=options if meth.startswith("design") else None)
        r.pop("patterns", None)
        r.pop("combination", None)
        for c in ("kmeans", "linear", "linear_balanced", "linear_floor"):
            if c in r:
                r[c]["recall"] = named_recall(r[c]["recall"], classes)
        out["methods"][meth] = r
    return out


def holdout_table(holdout: dict, classes) -> str:
    names = [str(c) for c in (classes or [])]
    rows = []
    for meth, r in holdout["methods"].items():
        rec = r["kmeans"]["recall"]
        bal = r["linear_balanced"]["recall"]
        floor = r.get("linear_floor", {}).get("recall")
        rows.append([meth, str(r["captures"]),
                     f"{r['kmeans']['accuracy']:.3f} ± {r['kmeans']['se']:.3f}",
                     f"{r['linear']['accuracy']:.3f} ± {r['linear']['se']:.3f}",
                     " / ".join(f"{v:.2f}" for v in rec.values()),
                     " / ".join(f"{v:.2f}" for v in bal.values())]
                    + ([" / ".join(f"{v:.2f}" for v in floor.values())] if floor else []))
    extra = ["recall (linear, recall floor)"] if any(
        "linear_floor" in r for r in holdout["methods"].values()) else []
    return table(["method", "captures", "k-means", "linear",
                  "recall (k-means): " + " / ".join(names),
                  "recall (linear, balanced)"] + extra, rows,
                 f"on {holdout['pixels']} pixels of held-out instances the design never saw")


def design_table(evaluation: dict, classes, captures: int) -> str:
    from catadioptric.output.results import BUDGET_HEADER, budget_rows
    return table(BUDGET_HEADER, budget_rows({"accuracy": {str(captures): evaluation["methods"]}},
                                            classes, evaluation.get("pixels")),
                 f"at the budget, ± 1 SE over {evaluation.get('pixels')} pixels "
                 f"({evaluation['protocol']})")


__all__ = ["cmd_design"]
