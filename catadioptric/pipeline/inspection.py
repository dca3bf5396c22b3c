"""A weights file applied as an inspection line applies it: its captures (rendered, or
simulated from a basis series with its recorded capture model), the features exactly as
the file defines them, and its recorded classifier — no refitting on the part inspected.

The file's definition (:func:`catadioptric.pipeline.pattern_files.row_captures`): each row is one
capture (its scale undone) or a ± pair (s⁺c⁺ − s⁻c⁻, eqs. 14–16); the rows' scores times
``combination`` (rows × l, where the file has one: a design's discriminant coordinates) are
the features; ``classifier`` (:func:`catadioptric.features.evaluation.record_classifiers`)
holds the k-means centres and the linear classifier fitted at design or fit time on the
design's own pixels, captured with its capture model.
"""
from __future__ import annotations

import numpy as np

from catadioptric.simulator.errors import InputError

from catadioptric.pipeline.pattern_files import capture_plan, combination_of, replay_capture_model, row_captures

#: The noise stream of simulated captures: ``default_rng([seed, NOISE_STREAM])``.
NOISE_STREAM = 0xD351


#: The recorded camera settings that make a render's images captures rather than radiance.
CAMERA_NOISE_KEYS = ("full_well", "read_noise_e", "bit_depth", "hdr_exposures")


def captured_by_a_camera(meta: dict) -> bool:
    """Whether a series file's images went through a non-ideal camera (its recorded
    ``camera_model``): not the radiance a capture model can capture again."""
    cam = meta.get("camera_model") or {}
    return any(cam.get(k) for k in CAMERA_NOISE_KEYS)


def series_render(meta: dict) -> dict:
    """How a series was rendered (rung, method, samples per pixel, seed), as ``design`` and
    ``fit`` record it: ``render`` renders the captures of their weights with more samples
    than the series had (:data:`catadioptric.render.render_cmd.CAPTURE_SPP_FACTOR`)."""
    return {k: meta.get(k) for k in ("rung", "method", "spp", "seed")}


def file_plan(info: dict, basis):
    """(P, M, names) of a weights file (its ``weights``/``rows``, ``names``, ``scale_rows``
    and ``combination``): P (m × k) the captures' patterns, M (k × l) the features from the
    captures (the rows' coefficients times the combination), names the captures'."""
    try:
        w = np.atleast_2d(np.asarray(info["weights"] if "weights" in info else
                                     [r["weights"] for r in info["rows"]], dtype=float))
    except (KeyError, TypeError, ValueError):
        raise InputError(f"{info.get('file', 'the weights file')}: no table of weights") from None
    names = info.get("names") or ([r["name"] for r in info["rows"]] if "rows" in info
                                  else [f"w{i:03d}" for i in range(w.shape[0])])
    if len(names) != w.shape[0]:
        raise InputError(f"{info.get('file', 'the weights file')}: {len(names)} names for "
                         f"{w.shape[0]} rows of weights")
    rows = row_captures(w, names, basis, scale_rows=info.get("scale_rows", True))
    P, M, parts = capture_plan(rows)
    C = combination_of(info, M.shape[1])
    return P, (M if C is None else M @ C), parts


def simulate_captures(X, P, names, cameras, projector, *, seed: int) -> np.ndarray:
    """The captures (n × k) of the pixels X (n × m, a basis series' rows) under the patterns
    P (m × k) as the projector shows them, each read by its camera (``cameras``: capture
    name → :class:`~catadioptric.simulator.capture.camera.CameraModel`, None: ideal);
    deterministic for ``seed``."""
    from catadioptric.features.design import shown
    S = shown(P, projector)
    rng = np.random.default_rng([seed, NOISE_STREAM])
    cols = []
    for j, name in enumerate(names):
        radiance = np.asarray(X, float) @ S[:, j]
        cam = None if cameras is None else cameras[name]
        cols.append(radiance if cam is None else cam.capture(radiance, rng).astype(np.float64))
    return np.stack(cols, 1)


def series_features(X, info: dict, basis, *, seed: int, overrides: dict | None = None):
    """The features (n × l) of the pixels X of a basis series captured as the weights file
    ``info`` records (:func:`replay_capture_model`; none recorded: ideal captures), and what
    was used (the capture model's record, or None)."""
    P, M, names = file_plan(info, basis)
    replay = replay_capture_model(info, names, overrides or {})
    cameras, projector, used = replay if replay is not None else (None, None, None)
    return simulate_captures(X, P, names, cameras, projector, seed=seed) @ M, used


def recorded_classifier(X, y, info: dict, basis, *, classes, seed: int,
                        class_weight: str | None = None,
                        recall_floor: tuple | None = None) -> dict:
    """The classifiers an inspection line deploys with the weights ``info``, fitted on the
    pixels X (n × m) of the series they were made on, captured once with their capture
    model (:func:`series_features`, noise ``seed``;
    :func:`catadioptric.features.evaluation.record_classifiers`), and their accuracy
    there (``training``): what ``inspect --series`` of the same series and seed gives.
    ``class_weight``: the linear classifier's (``"balanced"``: for a rare class);
    ``recall_floor`` = (label, floor): its logit of that class raised to the floor."""
    from catadioptric.features.evaluation import (CLASSIFIERS, accuracy_report,
                                                  record_classifiers, recorded_predict)
    F, _ = series_features(X, info, basis, seed=seed)
    rec = record_classifiers(F, y, classes=classes, seed=seed, class_weight=class_weight,
                             recall_floor=recall_floor)
    pred = {c: recorded_predict(rec, F, c) for c in CLASSIFIERS}
    rec["training"] = {**accuracy_report(y, pred, classes=classes), "noise_seed": seed,
                       "is": "the recorded classifiers on the pixels they were fitted on, "
                             "captured once with the capture model (noise seed): what "
                             "'inspect --series' of the same series and --seed reproduces"}
    return rec


def design_weights(X, y, basis, *, captures: int, sensor, budget: float, r_ref: float,
                   projector, seed: int, classes, sources: dict, signed: bool = False,
                   class_weight: str = "size", r_ref_is: str | None = None,
                   groups=None, design_options: dict | None = None,
                   recall_floor: tuple | None = None):
    """Patterns designed for the pixels X (n × m) of a basis series at the budget
    (:class:`catadioptric.features.design.PatternDesign`) and the weights file's content:
    one row per capture (what the projector shows, projected as it is: ``scale_rows``
    false), the combination, the capture model and the recorded classifiers. Returns
    (the fitted design, the content). ``groups`` (the instance of every row) and
    ``design_options`` (``instances``, ``objective``, ``instance_weight``): a design across
    instances, for the rarest class."""
    from catadioptric.features.design import PatternDesign

    from catadioptric.pipeline.pattern_files import capture_model_record
    est = PatternDesign(captures=captures, signed=signed, class_weight=class_weight,
                        full_well=sensor.full_well, read_noise=sensor.read_noise,
                        adc_bits=sensor.adc_bits, budget=budget, r_ref=r_ref,
                        projector=projector, seed=seed, **(design_options or {})
                        ).fit(X, y, groups)
    names = [f"design_{i + 1}" for i in range(est.patterns_.shape[1])]
    info = {"weights": est.patterns_.T.tolist(), "names": names, "scale_rows": False,
            "combination": est.combination_.tolist(), "classes": classes,
            "capture_model": capture_model_record(
                est.patterns_, names, X, sensor=sensor, budget=budget, r_ref=r_ref,
                projector=projector, sources=sources,
                **({"r_ref_is": r_ref_is} if r_ref_is else {}))}
    if est.patterns_.max(axis=0).min() > 0:  # a dark capture: the command refuses it
        # a design for the rarest class deploys the linear classifier that weighs every
        # class the same
        rare = (class_weight == "balanced"
                or (design_options or {}).get("objective", "fisher") != "fisher")
        info["classifier"] = recorded_classifier(X, y, info, basis, classes=classes, seed=seed,
                                                 class_weight="balanced" if rare else None,
                                                 recall_floor=recall_floor)
    return est, info


def image_features(images, channel_names, info: dict) -> tuple[np.ndarray, list[str]]:
    """The feature images (l, H, W) of rendered captures (``images`` (k, H, W), one channel
    per capture, named as ``render`` names them) as the weights file defines them: each
    row's score Σ coefficient · capture (a scaled single capture or s⁺c⁺ − s⁻c⁻), then the
    combination. Returns the images and their names (the rows', or ``feature_i``)."""
    rows = info.get("rows")
    if info.get("kind") != "weights" or not rows:
        raise InputError("not a rendered weights file (render it with --patterns w.json)")
    by_name = dict(zip(channel_names, images))
    scores = []
    for row in rows:
        missing = [p for p in row["parts"] if p not in by_name]
        if missing:
            raise InputError(f"channels {missing} of pattern {row['name']!r} are missing")
        if row["kind"] == "single":
            s = row["scale"] * np.asarray(by_name[row["parts"][0]], np.float64)
        else:
            s = 0.0
            for part in row["parts"]:
                sign, scale = ((1.0, row["scale_pos"]) if part.endswith("+")
                               else (-1.0, row["scale_neg"]))
                s = s + sign * scale * np.asarray(by_name[part], np.float64)
        scores.append(s)
    S = np.stack(scores)
    C = combination_of(info, S.shape[0])
    if C is None:
        return S, [r["name"] for r in rows]
    F = np.tensordot(C.T, S, axes=1)
    return F, [f"feature_{i + 1}" for i in range(F.shape[0])]


def classify(info: dict, F, y, classes) -> dict:
    """The weights file's recorded classifiers applied to features F (n × l) of labelled
    pixels y: accuracy and per-class recall with standard errors and pixel counts
    (:func:`catadioptric.features.evaluation.accuracy_report`), and the predictions.
    Classes must be the file's: labels of other classes are refused."""
    from catadioptric.features.evaluation import CLASSIFIERS, accuracy_report, recorded_predict
    rec = info.get("classifier")
    if rec is None:
        raise InputError(f"{info.get('file', 'the weights file')} records no classifier "
                         "(written by an older version, or not by design/fit): refit with "
                         "--refit")
    check_classes(info, classes, np.unique(y))
    pred = {c: recorded_predict(rec, F, c) for c in CLASSIFIERS}
    return {**accuracy_report(y, pred, classes=classes), "predictions": pred}


def check_classes(info: dict, classes, labels) -> None:
    """The labels inspected must be classes the file was made for, with the same names."""
    rec = info.get("classifier") or {}
    made = info.get("classes")
    if made is not None and classes is not None and list(made) != list(classes):
        raise InputError(f"the classes {list(classes)} are not those the weights were made "
                         f"for, {list(made)}")
    known = set(rec.get("labels", []))
    other = sorted(int(c) for c in labels if known and int(c) not in known)
    if other:
        raise InputError(f"labels {other} are not among the classes the weights were made "
                         f"for ({sorted(known)})")


__all__ = ["captured_by_a_camera", "series_render", "file_plan", "simulate_captures", "series_features", "recorded_classifier",
           "design_weights",
           "image_features",
           "classify", "check_classes", "NOISE_STREAM"]


def recorded_report(F, labels, info: dict, classes):
    """The recorded classifier on the scored pixels of feature images F (l, H, W)."""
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
