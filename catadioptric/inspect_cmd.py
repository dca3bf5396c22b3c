"""``catadioptric score`` and ``inspect``: a weights file's features and its recorded
classifier applied to captures (:mod:`.inspection`), the way an inspection line applies
part A's patterns and classifier to part B.

- ``score --series R.exr``: the captures ``render --patterns w.json`` wrote → the feature
  images as the weights file defines them, and, with labels, the recorded classifier's
  accuracy and per-class recall (± SE); ``--refit`` instead cross-validates k-means and a
  linear classifier refitted on the feature images themselves.
- ``inspect --weights w.json --captures R.exr | --series B.exr``: the same on captures of
  another instance, or on a basis series of it, whose captures are simulated with the
  file's capture model; a segmentation PNG beside the feature images.
"""
from __future__ import annotations

import os
import sys

import numpy as np

from catadioptric.simulator.errors import InputError

from .outputs import versions
from .paths import check_output_dir


def cmd_score(args) -> int:
    from catadioptric.simulator.files.exr import read_series

    from .inspection import image_features
    out = check_output_dir(args.out, what="--out")
    images, names, labels, meta = read_series(args.series)
    info = meta.get("patterns") or {}
    F, fnames = image_features(images, names, info)
    note = replayed_note(meta)
    refit = args.refit or (labels is not None and info.get("classifier") is None)
    if refit and not args.refit and not args.quiet:
        print(f"{args.series}: its weights record no classifier: cross-validated refit on "
              "the feature images (--refit)", file=sys.stderr)
    report = (refit_report(F, labels, meta.get("classes")) if refit else
              recorded_report(F, labels, info, meta.get("classes")))
    written = write_outputs(out, F, fnames, labels, meta, report, source=args.series,
                            extra={"rows": info.get("rows"),
                                   "combination": info.get("combination"),
                                   "captured_with": meta.get("camera_model")})
    if not args.quiet:
        if note:
            print(note, file=sys.stderr)
        print(f"wrote {', '.join(written)} in {out}", file=sys.stderr)
        if report is not None:
            print(report_lines(report), file=sys.stderr)
    return 0


def cmd_inspect(args) -> int:
    """The weights file's features and classifier on another instance (module docstring)."""
    from catadioptric.simulator.files.exr import read_series
    from catadioptric.simulator.optics.patterns import BasisPatterns

    from .inspection import captured_by_a_camera, image_features, series_features
    from .pattern_files import read_weights
    out = check_output_dir(args.out, what="--out")
    w, extra = read_weights(args.weights, what="--weights")
    info = {**extra, "weights": w.tolist(), "file": os.path.abspath(args.weights)}
    if "classifier" not in info:
        raise InputError(f"--weights {args.weights} records no classifier (written by "
                         "'design' or 'fit' of an older version?)")
    source = args.captures or args.series
    images, names, labels, meta = read_series(source)
    if labels is None:
        raise InputError(f"{source} has no label channel: inspect scores labelled pixels")
    check_same_basis(args.weights, extra.get("basis"), meta, source)
    if args.captures:
        rinfo = meta.get("patterns") or {}
        check_rendered_from(args.weights, w, extra, rinfo, meta, source)
        F, fnames = image_features(images, names, {**rinfo, "combination": extra.get(
            "combination"), "classifier": extra["classifier"]})
        how = "captures rendered through the device"
    else:
        if (meta.get("patterns") or {}).get("kind") != "basis":
            raise InputError(f"--series {source}: not a basis series (render it with "
                             "--patterns basis:N)")
        if captured_by_a_camera(meta):
            raise InputError(f"--series {source} was captured by a noisy camera: inspect "
                             "simulates the weights' captures from an ideal basis series")
        G = images.reshape(len(names), -1).T.astype(np.float64)
        keep = labels.ravel() >= 0
        Fk, used = series_features(G[keep], info, BasisPatterns.from_dict(extra["basis"]),
                                   seed=args.seed)
        F = np.zeros((Fk.shape[1], G.shape[0]))
        F[:, keep] = Fk.T
        F = F.reshape((Fk.shape[1],) + labels.shape)
        rows = extra.get("names") or [f"w{i:03d}" for i in range(w.shape[0])]
        fnames = (list(rows) if extra.get("combination") is None
                  else [f"feature_{i + 1}" for i in range(Fk.shape[1])])
        how = ("captures simulated from the basis series with the weights' capture model "
               f"(noise seed {args.seed})" if used else "ideal captures simulated from the "
               "basis series (the weights record no capture model)")
    report = recorded_report(F, labels, info, meta.get("classes"))
    report["inspected"] = {"source": os.path.abspath(source), "how": how,
                           "weights": info["file"]}
    written = write_outputs(out, F, fnames, labels, meta, report, source=source,
                            extra={"weights": info["file"], "how": how},
                            segmentation=True, name="inspect")
    if not args.quiet:
        print(f"inspected {source} ({how}) with {args.weights}", file=sys.stderr)
        print(f"wrote {', '.join(written)} in {out}", file=sys.stderr)
        print(report_lines(report), file=sys.stderr)
    return 0


def check_same_basis(weights: str, basis: dict | None, meta: dict, source: str) -> None:
    """The instance must have been rendered over the basis the weights were made on."""
    theirs = (meta.get("patterns") or {}).get("basis")
    if basis is None or theirs is None:
        raise InputError(f"{weights if basis is None else source}: no basis recorded")
    same = (len(basis["theta_deg"]) == len(theirs["theta_deg"])
            and np.allclose(basis["theta_deg"], theirs["theta_deg"], atol=1e-6)
            and np.allclose(basis["phi_deg"], theirs["phi_deg"], atol=1e-6)
            and all(np.isclose(basis.get(k, np.nan), theirs.get(k, np.nan))
                    for k in ("delta_deg", "theta_min_deg", "theta_max_deg")))
    if not same:
        raise InputError(f"{source} was rendered over another basis (other device or caps) "
                         f"than {weights} was made on")


def check_rendered_from(weights: str, w, extra: dict, rinfo: dict, meta: dict,
                        source: str) -> None:
    """Captures must be those of these weights, under their capture model."""
    from .inspection import captured_by_a_camera
    rows = rinfo.get("rows") if rinfo.get("kind") == "weights" else None
    if not rows:
        raise InputError(f"--captures {source}: not rendered from a weights file (render "
                         f"--patterns {weights})")
    theirs = np.array([r["weights"] for r in rows], dtype=float)
    if theirs.shape != w.shape or not np.allclose(theirs, w, rtol=1e-9, atol=1e-12):
        raise InputError(f"--captures {source} was rendered from other weights than "
                         f"{weights}")
    cm = extra.get("capture_model")
    used = meta.get("camera_model") if isinstance(meta.get("camera_model"), dict) else {}
    if cm is not None:
        flags = sorted(k for k, v in (used.get("sources") or {}).items() if v != "weights file")
        other = [] if "sources" not in used else differences(cm, used)
        if "sources" not in used or flags or other:
            why = (f"flags: {', '.join(flags)}" if flags else
                   f"it differs in {', '.join(other)}" if other else "none replayed")
            raise InputError(f"--captures {source} was captured under another capture model "
                             f"than {weights} records ({why}); render it again from "
                             f"{weights} without those flags")
    elif captured_by_a_camera(meta):
        raise InputError(f"--captures {source} was captured by a noisy camera, and {weights} "
                         "records no capture model for it")


def differences(recorded: dict, used: dict) -> list[str]:
    """The keys in which a render's replayed capture model (``used``) differs from a weights
    file's (``recorded``): the sensor, the projector, the budget, R_ref, each capture's
    exposure and frames."""
    out = []

    def same(a, b):
        return a is not None and b is not None and np.isclose(float(a), float(b), rtol=1e-9)
    for k in ("full_well_e", "read_noise_e", "adc_bits"):
        if not same(recorded["sensor"].get(k), (used.get("sensor") or {}).get(k)):
            out.append(k)
    for k in ("bits", "gamma"):
        if not same(recorded["projector"].get(k), (used.get("projector") or {}).get(k)):
            out.append(f"projector {k}")
    for k in ("budget_t_fw", "r_ref"):
        if not same(recorded.get(k), used.get(k)):
            out.append(k)
    caps = used.get("captures") or {}
    for c in recorded["captures"]:
        u = caps.get(c["name"]) or {}
        if not (same(c["exposure_t_fw"], u.get("exposure_t_fw"))
                and same(c["frames"], u.get("frames"))):
            out.append(f"capture {c['name']}")
    return out


def replayed_note(meta: dict) -> str:
    """One line where the captures were rendered with flags over the file's capture model."""
    used = meta.get("camera_model")
    if not isinstance(used, dict) or "sources" not in used:
        return ""
    flags = sorted(k for k, v in used["sources"].items() if v != "weights file")
    return (f"note: captured with flags over the weights file's capture model ({', '.join(flags)}): "
            "its classifier was fitted under the recorded one" if flags else "")


def recorded_report(F, labels, info: dict, classes):
    """The recorded classifier on the scored pixels of feature images F (l, H, W)."""
    from .inspection import classify
    if labels is None:
        return None
    lab = np.asarray(labels).ravel()
    keep = lab >= 0
    Z = np.stack([f.ravel() for f in F], 1)[keep]
    from catadioptric.features.evaluation import feature_sides
    r = classify(info, Z, lab[keep], classes)
    r["sides"] = feature_sides(Z, lab[keep], classes=classes)
    pred = np.where(lab == -2, -2, -1).astype(np.int16)
    r["segmentation"] = {}
    for clf, p in r.pop("predictions").items():
        img = pred.copy()
        img[keep] = p
        r["segmentation"][clf] = img.reshape(np.asarray(labels).shape)
    r["protocol"] = ("the classifiers recorded in the weights file (fitted at design or fit "
                     "time on its own pixels, captured with its capture model), applied "
                     "without refitting; ± 1 binomial SE")
    return r


def refit_report(F, labels, classes):
    """``--refit``: k-means and a linear classifier refitted on the feature images by
    cross-validation (:func:`catadioptric.features.evaluation.feature_report`)."""
    if labels is None:
        return None
    from catadioptric.features.evaluation import feature_report
    lab = np.asarray(labels).ravel()
    keep = lab >= 0
    if np.unique(lab[keep]).size < 2:
        return None
    Z = np.stack([s.ravel() for s in F], 1)[keep]
    r = feature_report(Z, lab[keep], None, classes=classes)
    r["refit"] = True
    return r


def write_outputs(out, F, fnames, labels, meta, report, *, source, extra: dict,
                  segmentation: bool = True, name: str = "scores") -> list[str]:
    """``name``.exr (the feature images), a PNG per feature, with labels ``name``.json (the
    report) and a segmentation PNG per recorded classifier."""
    from catadioptric.simulator.files.exr import write_series
    from catadioptric.simulator.files.io import write_json

    from . import figures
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
    from .outputs import fit_lines, table
    if report.get("refit"):
        return fit_lines(report, [f"feature {i + 1}" for i in range(len(report["sides"]))])
    classes = list(report["pixels_per_class"])
    rows = [[clf, f"{a['value']:.4f} ± {a['se']:.4f}",
             *(f"{report['recall'][clf][c]['value']:.4f} ± {report['recall'][clf][c]['se']:.4f}"
               for c in classes)] for clf, a in report["accuracy"].items()]
    head = ["classifier", f"accuracy ({report['pixels']} px)",
            *(f"recall {c} ({report['pixels_per_class'][c]} px)" for c in classes)]
    return table(head, rows, "the weights' recorded classifiers (no refitting), ± 1 SE")


__all__ = ["cmd_score", "cmd_inspect"]
