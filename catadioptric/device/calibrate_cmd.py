"""``catadioptric calibrate --captured T.exr --scene target.toml --out DIR``: the device as
built, fitted to the captured basis series of a calibration target
(:mod:`catadioptric.pipeline.calibration`): the mirror's focal length and roughness, the
target's offset and tilt from F (``--fit``), the gain, and with ``--ramp`` the projector's
γ. Writes ``DIR/calibration.json`` (the values, their SE, the residuals before and after),
``DIR/calibrated.toml`` (the target's scene with the fitted values as the scene's own: the
device as built, the target where it was found) and, with ``--apply-to S.toml``,
``DIR/<S>_calibrated.toml`` (scene S with the fitted device as its own: for projector images
made anew with it) and ``DIR/<S>_as_built.toml`` (scene S as it is, on the fitted device:
what images made with S show, e.g. captures taken before the calibration)."""
from __future__ import annotations

import os
import sys

import numpy as np

from catadioptric.output.paths import check_output_dir


def fitted_tables(tables: dict, cfg, device: dict, gamma: dict | None) -> dict:
    """A scene file's ``tables`` with the fitted device as its own: [device]
    focal_length_mm (the rim kept where it was, [mm]), [optics] mirror_alpha, [projector]
    gamma, and no ``true_*`` key left (the device now is as the file says)."""
    out = dict(tables)
    dev = {k: v for k, v in out.get("device", {}).items() if k != "true_focal_length_mm"}
    if "focal_length_mm" in device:
        dev.update(focal_length_mm=float(device["focal_length_mm"]),
                   rim_radius_mm=float(cfg.device.rim_radius_mm))
    opt = {k: v for k, v in out.get("optics", {}).items() if k != "true_mirror_alpha"}
    if "mirror_alpha" in device:
        opt["mirror_alpha"] = float(device["mirror_alpha"])
    proj = {k: v for k, v in out.get("projector", {}).items() if k != "true_gamma"}
    if gamma is not None:
        proj["gamma"] = float(gamma["true_gamma"])
    for name, table in (("device", dev), ("optics", opt), ("projector", proj)):
        if table:
            out[name] = table
        else:
            out.pop(name, None)
    return out


def as_built_tables(tables: dict, device: dict, gamma: dict | None) -> dict:
    """A scene file's ``tables`` as they are, with the fitted device as built beside them
    ([device] true_focal_length_mm, [optics] true_mirror_alpha, [projector] true_gamma):
    what the device shows for projector images made with the scene's own values, e.g. the
    captures taken before the calibration."""
    out = {k: dict(v) if isinstance(v, dict) else v for k, v in tables.items()}
    if "focal_length_mm" in device:
        out.setdefault("device", {})["true_focal_length_mm"] = float(device["focal_length_mm"])
    if "mirror_alpha" in device:
        out.setdefault("optics", {})["true_mirror_alpha"] = float(device["mirror_alpha"])
    if gamma is not None:
        out.setdefault("projector", {})["true_gamma"] = float(gamma["true_gamma"])
    return out


def cmd_calibrate(args) -> int:
    from catadioptric.simulator.errors import InputError
    from catadioptric.simulator.files.exr import read_series
    from catadioptric.simulator.files.io import write_json

    from catadioptric.output.results import table, versions
    from catadioptric.pipeline import calibration as cal
    from catadioptric.pipeline.captured import read_ramp
    from catadioptric.pipeline.comparison import same_caps
    from catadioptric.pipeline.request import configure
    from catadioptric.pipeline.scene_files import read_scene_tables, rebased, write_scene
    out = check_output_dir(args.out, what="--out")
    if not args.scene:
        raise InputError("calibrate needs --scene: the target's scene file, as assumed")
    say = (lambda *a: None) if args.quiet else (lambda *a: print(*a, file=sys.stderr))
    unknowns = cal.parse_fit(args.fit)
    C, _, labels, meta = read_series(args.captured)
    if (meta.get("patterns") or {}).get("kind") != "basis":
        raise InputError(f"--captured {args.captured}: not a basis series (import the "
                         "target's captures under the basis)")
    cfg = configure(args.scene).replace(camera={"resolution": int(C.shape[2])})
    basis = cfg.basis.patterns(cfg.device)
    got = meta["patterns"].get("basis") or {}
    if not same_caps(got, basis.to_dict()):
        raise InputError(f"--captured {args.captured} was captured under "
                         f"{len(got.get('theta_deg') or [])} caps other than the scene's "
                         f"{basis.m} (import it with this scene)")
    tables = {name: read_scene_tables(p) for name, p in
              (("target", args.scene), ("apply", args.apply_to)) if p}
    gamma = None
    if args.ramp:
        scored = labels >= 0 if labels is not None else np.ones(C.shape[1:], bool)
        levels, images, files = read_ramp(args.ramp, shape=C.shape[1:], dark=args.dark)
        gamma = cal.fit_gamma(levels, images[:, scored].mean(1), gamma=cfg.projector.gamma)
        gamma["files"] = files
        say(f"projector γ: {gamma['true_gamma']:.4f} ± {gamma['se']:.4f} (assumed "
            f"{cfg.projector.gamma:g}; {len(levels)} ramp levels)")
    say(f"fitting {', '.join(unknowns)} to {args.captured} ({C.shape[2]}×{C.shape[1]} px, "
        f"{basis.m} caps; one-pass renders at spp {args.spp}) …")
    fit = cal.fit_device(C, cfg, unknowns=unknowns, spp=args.spp, seed=args.seed,
                         gamma=None if gamma is None else gamma["true_gamma"], log=say)
    os.makedirs(out, exist_ok=True)
    folder = os.path.dirname(os.path.abspath(args.scene))
    device = fit["values"]
    header = (f"written by catadioptric calibrate from {os.path.abspath(args.captured)}:\n"
              "the device as built (fitted) and the target where it was found")
    target = fitted_tables(rebased(tables["target"], folder), cfg, device, gamma)
    if any(device.get(k) for k in cal.POSE):
        posed = cal.posed(cfg, cal.pose_matrix(**{k: device.get(k, 0.0) for k in cal.POSE}))
        target["object"] = [{**o, "transform": {"matrix": p["transform"]["matrix"]}}
                            for o, p in zip(target["object"], posed.object["objects"])]
    write_scene(os.path.join(out, "calibrated.toml"), target, header=header)
    written = ["calibration.json", "calibrated.toml"]
    if args.apply_to:
        stem = os.path.splitext(os.path.basename(args.apply_to))[0]
        own = rebased(tables["apply"], os.path.dirname(os.path.abspath(args.apply_to)))
        fitted = {k: v for k, v in device.items() if k not in cal.POSE}
        write_scene(os.path.join(out, f"{stem}_calibrated.toml"),
                    fitted_tables(own, cfg, fitted, gamma),
                    header=f"written by catadioptric calibrate: {args.apply_to} with the "
                           "device as fitted, for projector images made anew with it")
        write_scene(os.path.join(out, f"{stem}_as_built.toml"),
                    as_built_tables(own, fitted, gamma),
                    header=f"written by catadioptric calibrate: {args.apply_to} as it is, on "
                           "the device as fitted (what images made with it show)")
        written += [f"{stem}_calibrated.toml", f"{stem}_as_built.toml"]
    write_json(os.path.join(out, "calibration.json"), {
        "format": "catadioptric calibration 1", "captured": os.path.abspath(args.captured),
        "scene": os.path.abspath(args.scene), "fit": fit, "gamma": gamma,
        "unknowns": {n: cal.UNKNOWNS[n][0] for n in unknowns}, "versions": versions()})
    rows = [[n, f"{fit['assumed'][n]:g}", f"{v:.4f} ± {fit['se'][n]:.4f}", fit["units"][n]]
            for n, v in device.items()]
    if gamma is not None:
        rows.append(["projector γ", f"{gamma['assumed_gamma']:g}",
                     f"{gamma['true_gamma']:.4f} ± {gamma['se']:.4f}", "1"])
    say(table(["unknown", "assumed", "fitted ± SE (a floor)", "unit"], rows,
              f"the device as built, gain {fit['gain']:.4g}; residual RMS "
              f"{fit['rms_assumed']:.4f} at the assumed values, {fit['rms_fitted']:.4f} "
              "fitted"))
    say(f"wrote {', '.join(written)} in {out}")
    return 0


__all__ = ["cmd_calibrate", "fitted_tables", "as_built_tables"]
