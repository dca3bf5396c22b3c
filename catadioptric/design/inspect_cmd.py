"""``catadioptric inspect --weights w.json --captures R.exr | --series B.exr``: a weights
file's features and its recorded classifier applied to captures of another instance
(:mod:`catadioptric.pipeline.inspection`), the way an inspection line applies part A's
patterns and classifier to part B: to captures rendered through the device, or to a basis
series of it whose captures are simulated with the file's capture model; a segmentation PNG
beside the feature images. ``score`` (:mod:`catadioptric.fit.score_cmd`) is the same on the
captures of the part the weights were fitted on."""
from __future__ import annotations

import os
import sys

import numpy as np

from catadioptric.simulator.errors import InputError

from catadioptric.output.feature_images import report_lines, write_feature_images
from catadioptric.pipeline.inspection import recorded_report
from catadioptric.output.paths import check_output_dir




def cmd_inspect(args) -> int:
    """The weights file's features and classifier on another instance (module docstring)."""
    from catadioptric.simulator.files.exr import read_series
    from catadioptric.simulator.optics.patterns import BasisPatterns

    from catadioptric.pipeline.inspection import captured_by_a_camera, image_features, series_features
    from catadioptric.pipeline.pattern_files import read_weights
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
    written = write_feature_images(out, F, fnames, labels, meta, report, source=source,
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
    from catadioptric.pipeline.inspection import captured_by_a_camera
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












__all__ = ["cmd_inspect"]
