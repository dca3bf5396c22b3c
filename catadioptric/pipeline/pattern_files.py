"""Patterns named on the command line: ``uniform``, ``basis:N``, weights files (``.npy``,
``.json`` from ``fit``, text), read and checked before anything renders (empty and
truncated files are bad input: one line naming the file)."""
from __future__ import annotations

import json
import math
import os

import numpy as np

from catadioptric.simulator.errors import InputError


def read_weights(spec: str, what: str = "--patterns") -> tuple[np.ndarray, dict]:
    """Weights over the basis from a file: ``.npy``, ``.json`` (an array of rows, or an
    object with ``weights`` as written by ``catadioptric fit``), or text (``.csv``: commas).
    Returns (k × m array, the JSON object's other keys); errors name the flag ``what``."""
    if not os.path.isfile(spec):
        if what != "--patterns":
            raise InputError(f"{what}: no such weights file: {spec}")
        raise InputError(f"--patterns: expected 'uniform', 'basis:N' or a weights file; "
                         f"no such file: {spec}")
    extra = {}
    try:
        if spec.endswith(".npy"):
            w = np.load(spec, allow_pickle=False)
        elif spec.endswith(".json"):
            with open(spec, encoding="utf-8") as f:
                obj = json.load(f)
            if isinstance(obj, dict):
                if "weights" not in obj:
                    raise InputError(f"{what}: {spec} has no 'weights' key")
                extra = {k: v for k, v in obj.items() if k != "weights"}
                obj = obj["weights"]
            w = np.asarray(obj, dtype=float)
        else:
            import warnings
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # numpy warns on empty files
                w = np.loadtxt(spec, delimiter="," if spec.endswith(".csv") else None,
                               ndmin=2)
    except InputError:
        raise
    except (ValueError, TypeError, EOFError, OSError, UnicodeDecodeError) as e:
        # empty (EOFError), truncated or malformed files, and JSON whose 'weights' is not
        # a table of numbers (TypeError)
        raise InputError(f"{what}: cannot read weights from {spec} "
                         f"({type(e).__name__}: {e})") from None
    try:
        w = np.atleast_2d(np.asarray(w, dtype=float))
    except (ValueError, TypeError) as e:
        raise InputError(f"{what}: {spec} holds no table of numbers ({e})") from None
    names = extra.get("names")
    if names is not None and not (isinstance(names, list)
                                  and all(isinstance(n, str) and n for n in names)):
        raise InputError(f"{what}: {spec}: 'names' must be a list of non-empty strings")
    if w.ndim != 2 or w.size == 0:
        raise InputError(f"{what}: {spec} holds no k × m weights (shape {w.shape})")
    if not np.all(np.isfinite(w)):
        raise InputError(f"{what}: {spec} holds non-finite weights")
    return w, extra


def row_captures(w, names, basis, *, scale_rows: bool = True) -> list[dict]:
    """The captures a weights file's rows (k × m) are projected as, one entry per row:
    ``{"name", "kind": "single"|"pair", "parts": [(capture name, weights (m,) in [0, 1],
    coefficient)]}``, the row's feature being Σ coefficient · capture (eqs. 14–16). A
    non-negative row is one capture, scaled into the projector range (peak 1, the scale its
    coefficient) unless ``scale_rows`` is False (a design's rows are the captures as
    designed: projector levels, shown as they are); a signed row is a ± pair of parts
    scaled to peak 1 (:func:`~catadioptric.simulator.optics.patterns.split_pattern`), the
    coefficients +s⁺ and −s⁻. ``render`` projects these parts, ``score`` combines their
    images, and ``fit`` and ``design`` record their capture model."""
    from catadioptric.simulator.optics.patterns import split_pattern
    out = []
    for name, row in zip(names, np.asarray(w, dtype=float)):
        if np.all(row >= 0):
            if not np.any(row > 0):
                raise InputError(f"row {name!r} is all zero")
            scale = basis.max_radiance(row)
            if not (math.isfinite(scale) and scale > 0):
                raise InputError(f"row {name!r} cannot be scaled into the projector range")
            if not scale_rows:
                # a designed row is shown as it is, unless its caps overlap into more than
                # the projector's full output: then it is scaled down to it (the design's
                # model, G·p, has no such limit), its coefficient the scale
                scale = max(scale, 1.0)
            out.append({"name": name, "kind": "single",
                        "parts": [(name, row / scale, scale)]})
        else:
            pair = split_pattern(row, basis, name=name)
            if not all(math.isfinite(v) for v in (pair.scale_pos, pair.scale_neg)):
                raise InputError(f"row {name!r} cannot be scaled")
            # the parts that are not zero everywhere (a row ≤ 0 has no + part to capture)
            out.append({"name": name, "kind": "pair", "scale_pos": pair.scale_pos,
                        "scale_neg": pair.scale_neg,
                        "parts": [(p.name, p.weights,
                                   pair.scale_pos if p is pair.positive else -pair.scale_neg)
                                  for p in pair.patterns]})
    return out


def capture_plan(rows: list[dict]) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """(P, M, names) of :func:`row_captures`: P (m × k) the captures' patterns as columns,
    M (k × rows) their coefficients (the rows' features = captures · M), and the capture
    names, in the order ``render`` writes them."""
    parts = [p for r in rows for p in r["parts"]]
    P = np.stack([w for _, w, _ in parts], 1)
    M = np.zeros((len(parts), len(rows)))
    j = 0
    for i, r in enumerate(rows):
        for _, _, coef in r["parts"]:
            M[j, i] = coef
            j += 1
    return P, M, [n for n, _, _ in parts]


def parse_patterns(spec: str, basis):
    """``uniform``, ``basis:N`` or a weights file (k × m). Every row becomes emittable
    (:func:`row_captures`): a non-negative row is scaled into the projector range (peak 1,
    its scale kept) unless the file says its rows are the captures as designed
    (``"scale_rows": false``, as ``design`` writes), a signed row is split into a ± pair
    (eqs. 15–16).

    Returns (patterns, description for the metadata)."""
    from catadioptric.simulator.optics.patterns import Pattern, basis_series, uniform_pattern

    if spec == "uniform":
        return [uniform_pattern()], {"kind": "uniform"}
    if spec.startswith("basis:"):
        return basis_series(basis), {"kind": "basis", "basis": basis.to_dict()}
    w, extra = read_weights(spec)
    fitted = extra.get("basis")
    if isinstance(fitted, dict) and "theta_deg" in fitted:
        same = (len(fitted["theta_deg"]) == basis.m and np.allclose(
            np.radians(fitted["theta_deg"]), basis.theta, atol=1e-6) and np.allclose(
            np.radians(fitted["phi_deg"]), basis.phi, atol=1e-6))
        if not same:
            raise InputError(f"--patterns: {spec} was fitted on another basis (other device "
                             "or caps) than the scene's")
    if w.shape[1] != basis.m:
        raise InputError(f"--patterns: {spec} holds weights of shape {w.shape}; expected "
                         f"(k, m = {basis.m}) for the scene's basis")
    names = extra.get("names") or [f"w{i:03d}" for i in range(w.shape[0])]
    if len(names) != w.shape[0] or len(set(names)) != len(names):
        raise InputError(f"--patterns: {spec}: 'names' must be {w.shape[0]} unique names")
    scale_rows = extra.get("scale_rows", True)
    if not isinstance(scale_rows, bool):
        raise InputError(f"--patterns: {spec}: 'scale_rows' must be true or false")
    try:
        captured = row_captures(w, names, basis, scale_rows=scale_rows)
    except InputError as e:
        raise InputError(f"--patterns: {spec}: {e}") from None
    parts = [n for r in captured for n, _, _ in r["parts"]]
    if len(set(parts)) != len(parts):
        raise InputError(f"--patterns: {spec}: the rows' captures {parts} are not uniquely "
                         "named (a row 'a' of ± parts 'a+', 'a-' beside a row 'a+'?)")
    patterns, rows = [], []
    for r, row in zip(captured, w):
        patterns += [Pattern(n, p) for n, p, _ in r["parts"]]
        if r["kind"] == "single":
            rows.append({"name": r["name"], "kind": "single", "scale": r["parts"][0][2],
                         "parts": [r["name"]], "weights": row.tolist()})
        else:
            rows.append({"name": r["name"], "kind": "pair", "scale_pos": r["scale_pos"],
                         "scale_neg": r["scale_neg"],
                         "parts": [n for n, _, _ in r["parts"]], "weights": row.tolist()})
    info = {"kind": "weights", "file": os.path.abspath(spec), "rows": rows,
            "basis": basis.to_dict(), **{k: v for k, v in extra.items() if k != "names"}}
    check_combination(info)
    return patterns, info


def combination_of(info: dict, rows: int):
    """A weights file's ``combination`` (rows × features: the features from the rows'
    scores) as an array, None where it has none; one line unless it has one row per
    weights row (``rows``) and finite entries."""
    comb = info.get("combination")
    if comb is None:
        return None
    where = info.get("file", "weights file")
    try:
        C = np.asarray(comb, dtype=float)
    except (ValueError, TypeError):
        raise InputError(f"{where}: 'combination' is not a table of numbers") from None
    if C.ndim != 2 or C.shape[0] != rows or C.shape[1] < 1 or not np.all(np.isfinite(C)):
        raise InputError(f"{where}: 'combination' of shape {C.shape} does not combine its "
                         f"{rows} row(s) (expected ({rows}, l), finite)")
    return C


def check_combination(info: dict) -> None:
    """:func:`combination_of` a rendered weights file's rows, for the error alone."""
    combination_of(info, len(info.get("rows") or []))


# ---------------------------------------------------------------------------------------
# the capture model a weights file records (design, fit --budget) and render replays
# ---------------------------------------------------------------------------------------
CAPTURE_MODEL_IS = (
    "each capture: its pattern as the projector shows it (bits, linearised for gamma), "
    "exposed exposure_t_fw [t_FW: the time in which a pixel of radiance r_ref "
    "[W/(sr·m²)] fills the full well] in 'frames' equal frames, each with Poisson shot "
    "noise, read noise [e⁻ RMS per frame] and the ADC (adc_bits over the full well, black "
    "level 6 σ_r), summed and scaled back to radiance; frames: those that keep the "
    "capture's brightest scored pixel ('peak') below 95 % of the full well")


def capture_model_record(P, names, X, *, sensor, budget: float, r_ref: float, projector,
                         sources: dict, r_ref_is: str = "99th percentile of the scored "
                         "pixels under every cap at full output") -> dict:
    """The capture model of patterns P (m × k, the captures' weights in [0, 1]) over the
    scored pixels X (n × m) at ``budget`` [t_FW] split equally over the k captures, for the
    weights file (:data:`CAPTURE_MODEL_IS`): each capture's exposure, peak and frames as the
    budget studies capture it (:func:`catadioptric.features.budget.captured_features`)."""
    from catadioptric.features.design import shown
    from catadioptric.simulator.capture.budget import frames_needed
    k = P.shape[1]
    t = budget / k
    peaks = (np.asarray(X, float) @ shown(P, projector)).max(axis=0)
    return {"sensor": {"full_well_e": float(sensor.full_well),
                       "read_noise_e": float(sensor.read_noise),
                       "adc_bits": int(sensor.adc_bits), "source": sources["sensor"]},
            "projector": {"bits": int(projector.bits), "gamma": float(projector.gamma),
                          "source": sources["projector"]},
            "budget_t_fw": float(budget), "r_ref": float(r_ref),
            "r_ref_is": r_ref_is,
            "captures": [{"name": n, "exposure_t_fw": t, "peak": float(pk),
                          "frames": frames_needed(float(pk), t, sensor, r_ref)}
                         for n, pk in zip(names, peaks)],
            "is": CAPTURE_MODEL_IS}


#: The flags that may override a recorded capture model (render's names) → its keys.
REPLAY_FLAGS = {"full_well": "full_well_e", "read_noise": "read_noise_e",
                "bit_depth": "adc_bits", "budget": "budget_t_fw",
                "projector_bits": "bits", "projector_gamma": "gamma"}


def replay_capture_model(info: dict, parts: list[str], overrides: dict):
    """The cameras and projector that capture a weights file's parts as it recorded them
    (:func:`capture_model_record`), ``overrides`` (:data:`REPLAY_FLAGS` names → value or
    None) over the recorded values; a new budget splits again (each capture budget/k, its
    frames from its recorded peak). Returns ({part: CameraModel}, ProjectorModel, what was
    used: every value with its source, "weights file" or "flag"); None without a recorded
    capture model."""
    from catadioptric.features.design import MAX_FRAMES  # design's limit, render's too
    from catadioptric.simulator.capture.budget import Sensor, frames_needed
    from catadioptric.simulator.capture.camera import CameraModel, ProjectorModel
    cm = info.get("capture_model")
    if cm is None:
        return None
    where = info.get("file", "the weights file")
    try:
        sensor_rec = {k: float(cm["sensor"][k]) for k in ("full_well_e", "read_noise_e",
                                                          "adc_bits")}
        proj_rec = {"bits": float(cm["projector"]["bits"]),
                    "gamma": float(cm["projector"]["gamma"])}
        caps = {str(c["name"]): {"exposure_t_fw": float(c["exposure_t_fw"]),
                                 "peak": float(c["peak"]), "frames": c["frames"]}
                for c in cm["captures"]}
        r_ref, budget = float(cm["r_ref"]), float(cm["budget_t_fw"])
    except (KeyError, TypeError, ValueError, AttributeError):
        raise InputError(f"{where}: its 'capture_model' lacks or mistypes a key (sensor "
                         "full_well_e, read_noise_e, adc_bits; projector bits, gamma; "
                         "captures with name, exposure_t_fw, peak, frames; r_ref; "
                         "budget_t_fw)") from None
    bad = [n for n, c in caps.items() if not (
        math.isfinite(c["exposure_t_fw"]) and c["exposure_t_fw"] > 0 and math.isfinite(
            c["peak"]) and c["peak"] >= 0 and isinstance(c["frames"], int)
        and not isinstance(c["frames"], bool) and 1 <= c["frames"] <= MAX_FRAMES)]
    if bad or not (math.isfinite(r_ref) and r_ref > 0 and math.isfinite(budget) and budget > 0):
        raise InputError(f"{where}: its capture model holds impossible values ("
                         + (f"captures {bad}: exposure > 0, peak >= 0, frames an integer in "
                            f"[1, {MAX_FRAMES}]" if bad else "r_ref and budget_t_fw > 0")
                         + ")")
    if sorted(caps) != sorted(parts):
        raise InputError(f"{where}: its capture model's captures {sorted(caps)} are not its "
                         f"rows' parts {sorted(parts)}")
    used, source = {}, {}
    for flag, key in REPLAY_FLAGS.items():
        rec = {**sensor_rec, **proj_rec, "budget_t_fw": budget}
        v = overrides.get(flag)
        used[key], source[key] = (rec[key], "weights file") if v is None else (v, "flag")
    sensor = Sensor(full_well=float(used["full_well_e"]), read_noise=float(used["read_noise_e"]),
                    adc_bits=int(used["adc_bits"]))
    used["adc_bits"], used["bits"] = int(used["adc_bits"]), int(used["bits"])
    projector = ProjectorModel(gamma=float(used["gamma"]), bits=int(used["bits"]))
    t = float(used["budget_t_fw"]) / len(parts)
    cameras, per = {}, {}
    for name in parts:
        c = caps[name]
        exposure = t if source["budget_t_fw"] == "flag" else float(c["exposure_t_fw"])
        frames = (frames_needed(float(c["peak"]), exposure, sensor, r_ref)
                  if source["budget_t_fw"] == "flag" else int(c["frames"]))
        if frames > MAX_FRAMES:
            raise InputError(f"--budget {used['budget_t_fw']:g}: capture {name!r} would "
                             f"fill the well {frames} times (each a frame of its own): at "
                             f"most {MAX_FRAMES}; lower the budget")
        cameras[name] = CameraModel.at_budget(sensor, t=exposure, r_ref=r_ref, frames=frames)
        per[name] = {"exposure_t_fw": exposure, "frames": frames, "peak": float(c["peak"])}
    record = {"sensor": {k: used[k] for k in ("full_well_e", "read_noise_e", "adc_bits")},
              "projector": {"bits": int(used["bits"]), "gamma": float(used["gamma"])},
              "budget_t_fw": float(used["budget_t_fw"]), "r_ref": r_ref, "captures": per,
              "sources": source, "is": CAPTURE_MODEL_IS}
    return cameras, projector, record


__all__ = ["read_weights", "parse_patterns", "row_captures", "capture_plan",
           "capture_model_record", "check_combination", "combination_of",
           "replay_capture_model",
           "REPLAY_FLAGS"]
