"""Maps (a) camera noise at a fixed photon budget and (e) ± cancellation.

Map (a) has the patterns designed at each camera point (``design``:
:class:`catadioptric.features.design.PatternDesign`, 4 non-negative captures, as many as
FDA's two ± pairs, designed on the k-means training half at that point's sensor and
budget) beside FDA, PCA and uniform light; its captures are G·p of the rendered series
(what its optical captures equal where the demo's optical check passes), with the same
capture noise.
"""
from __future__ import annotations

import math

import numpy as np

from catadioptric.simulator.capture.budget import Sensor, capture, exposures, predicted_variance

from .config import StabilityConfig
from .rendered import Rendered, crossing, holdout_accuracy, mean_se


def _scores_at(rd: Rendered, sensor: Sensor, budget: float, rng, draws: int, *,
               design: bool = True):
    """Noisy captures at the budget → per method the scores (draws, n, l), and the clean
    scores; ``design``: with the patterns designed for this sensor (map (a); map (e) has
    no use for them)."""
    pairs_f = [p for p in rd.pairs if p.name.startswith("fda_")]
    pairs_p = [p for p in rd.pairs if p.name.startswith("pca_")]
    out = {}
    out["uniform"] = capture(rd.U, t=exposures(1, budget), sensor=sensor, r_ref=rd.r_ref,
                             rng=rng, draws=draws)[..., None]
    for tag, pairs in (("fda", pairs_f), ("pca", pairs_p)):
        n_cap = sum(p.n_images for p in pairs)
        t = exposures(n_cap, budget)
        sc = np.zeros((draws, rd.y.size, len(pairs)))
        for k, pair in enumerate(pairs):
            for part in pair.patterns:
                img = capture(rd.parts[part.name], t=t, sensor=sensor, r_ref=rd.r_ref, rng=rng,
                              draws=draws)
                sign, scale = ((1, pair.scale_pos) if part.name.endswith("+")
                               else (-1, pair.scale_neg))
                sc[..., k] += sign * scale * img
        out[f"{tag}_optical"] = sc
        W = np.stack([p.weights for p in pairs], 1)
        m = rd.G.shape[1]
        t = exposures(m, budget)
        dig = np.zeros((draws, rd.y.size, len(pairs)))
        for j in range(m):
            if not np.any(W[j]):
                continue
            img = capture(rd.G[:, j], t=t, sensor=sensor, r_ref=rd.r_ref, rng=rng, draws=draws)
            dig += img[..., None] * W[j]
        out[f"{tag}_digital"] = dig
    # the noise-free value of each side: its own rendered captures combined (so that the
    # measured noise is the camera's alone, not the render noise of the part images)
    clean = {"uniform": rd.U[:, None]}
    if design:
        des = design_at(rd, sensor, budget)
        k = des.patterns_.shape[1]
        dsc = np.zeros((draws, rd.y.size, des.combination_.shape[1]))
        for j in range(k):
            img = capture(rd.G @ des.patterns_[:, j], t=exposures(k, budget), sensor=sensor,
                          r_ref=rd.r_ref, rng=rng, draws=draws)
            dsc += img[..., None] * des.combination_[j]
        out["design"], clean["design"] = dsc, rd.G @ des.loadings_
    for tag, pairs in (("fda", pairs_f), ("pca", pairs_p)):
        clean[f"{tag}_optical"] = np.stack([optical_clean(rd, p) for p in pairs], 1)
        clean[f"{tag}_digital"] = np.stack([rd.G @ p.weights for p in pairs], 1)
    return out, clean

#: Captures of map (a)'s designed patterns: FDA's two ± pairs' worth.
DESIGN_CAPTURES = 4


def design_at(rd: Rendered, sensor: Sensor, budget: float):
    """The patterns designed on the training half for ``sensor`` at ``budget``: a design
    per grid point, from the FDA, PCA and flat starts only (no random ones: on the PCB's
    distant series at 10³ and 10⁵ e⁻ the best of these three was the best of five, the two
    random starts included, within 0.01 %)."""
    from catadioptric.features.design import PatternDesign
    return PatternDesign(captures=DESIGN_CAPTURES, full_well=sensor.full_well,
                         read_noise=sensor.read_noise, adc_bits=sensor.adc_bits, budget=budget,
                         r_ref=rd.r_ref, restarts=0).fit(rd.G[rd.train], rd.y[rd.train])


def optical_clean(rd: Rendered, pair) -> np.ndarray:
    """s⁺·g(L⁺) − s⁻·g(L⁻) of the rendered part images (no camera noise)."""
    out = np.zeros(rd.y.size)
    if pair.scale_pos > 0:
        out += pair.scale_pos * rd.parts[pair.positive.name]
    if pair.scale_neg > 0:
        out -= pair.scale_neg * rd.parts[pair.negative.name]
    return out

def _predicted_snr(rd: Rendered, sensor: Sensor, budget: float) -> dict:
    """Per feature and side, the score SNR the capture model predicts: std over pixels of
    the clean score / RMS over pixels of √(predicted variance)."""
    out = {}
    m = rd.G.shape[1]
    for tag in ("fda", "pca"):
        pairs = [p for p in rd.pairs if p.name.startswith(tag + "_")]
        n_cap = sum(p.n_images for p in pairs)
        for pair in pairs:
            clean = rd.G @ pair.weights
            var_o = np.zeros_like(clean)
            for part in pair.patterns:
                scale = pair.scale_pos if part.name.endswith("+") else pair.scale_neg
                var_o += scale ** 2 * predicted_variance(
                    rd.parts[part.name], t=exposures(n_cap, budget), sensor=sensor,
                    r_ref=rd.r_ref)
            var_d = np.zeros_like(clean)
            for j in range(m):
                if pair.weights[j]:
                    var_d += pair.weights[j] ** 2 * predicted_variance(
                        rd.G[:, j], t=exposures(m, budget), sensor=sensor, r_ref=rd.r_ref)
            sd_o, sd = optical_clean(rd, pair).std(), clean.std()
            out[pair.name] = {"optical": float(sd_o / math.sqrt(var_o.mean())),
                              "digital": float(sd / math.sqrt(var_d.mean())),
                              "cancellation": float(
                                  (pair.scale_pos * rd.parts.get(pair.positive.name, 0 * clean).mean()
                                   + pair.scale_neg * rd.parts.get(pair.negative.name, 0 * clean).mean())
                                  / max(abs(clean.mean()), 1e-30))}
    return out

def map_camera(rd: Rendered, sc: StabilityConfig, *, log=lambda *a: None) -> dict:
    """(a): accuracy and score SNR per method over read noise × full well (module doc)."""
    rng = np.random.default_rng(sc.seed + 11)
    grid = []
    for fw in sc.full_well:
        for rn in sc.read_noise:
            sensor = Sensor(full_well=float(fw), read_noise=float(rn))
            noisy, clean = _scores_at(rd, sensor, sc.budget, rng, sc.draws)
            point = {"full_well": fw, "read_noise": rn, "accuracy": {}, "snr": {},
                     "snr_predicted": _predicted_snr(rd, sensor, sc.budget)}
            for method, s in noisy.items():
                acc = [holdout_accuracy(s[d], rd.y, rd.train, seed=d) for d in range(sc.draws)]
                point["accuracy"][method] = mean_se(acc)
                c = clean[method]
                noise = np.sqrt(np.mean((s - c[None]) ** 2, axis=(0, 1)))
                point["snr"][method] = (c.std(0) / noise).round(4).tolist()
            for tag in ("fda", "pca"):
                o = np.array(point["snr"][f"{tag}_optical"])
                d = np.array(point["snr"][f"{tag}_digital"])
                point[f"{tag}_multiplexing_gain"] = (o / d).round(4).tolist()
            # the render noise of the optical score images against this sensor's noise
            pair = rd.pairs[0]
            rn_opt = math.sqrt(np.mean(sum(
                (pair.scale_pos if p.name.endswith("+") else pair.scale_neg) ** 2
                * rd.parts_noise[p.name] ** 2 for p in pair.patterns)))
            cam = optical_clean(rd, pair).std() / point["snr"]["fda_optical"][0]
            point["render_over_camera_noise"] = round(float(rn_opt / cam), 4)
            grid.append(point)
            log(f"  (a) FW {fw:g} e⁻, read noise {rn:g} e⁻: uniform "
                f"{point['accuracy']['uniform'][0]:.3f}, design "
                f"{point['accuracy']['design'][0]:.3f}, FDA optical "
                f"{point['accuracy']['fda_optical'][0]:.3f} / digital "
                f"{point['accuracy']['fda_digital'][0]:.3f}, gain "
                f"{point['fda_multiplexing_gain']}")
    # boundaries: per full well, the read noise where optical FDA falls to uniform light
    per_fw, gains = {}, []
    for fw in sc.full_well:
        pts = [p for p in grid if p["full_well"] == fw]
        xs = [max(p["read_noise"], 1e-3) for p in pts]
        d = [p["accuracy"]["fda_optical"][0] - p["accuracy"]["uniform"][0] for p in pts]
        e = [math.hypot(p["accuracy"]["fda_optical"][1], p["accuracy"]["uniform"][1])
             for p in pts]
        per_fw[f"{fw:g}"] = {"fda_optical_minus_uniform": d, "se": e,
                             "crossing_read_noise": crossing(xs, d, e),
                             "fda_optical_beats_uniform_at": [x for x, v, s in zip(xs, d, e)
                                                              if v > s]}
        gains += [min(p["fda_multiplexing_gain"]) for p in pts]
        dd = [p["accuracy"]["design"][0] - p["accuracy"]["uniform"][0] for p in pts]
        de = [math.hypot(p["accuracy"]["design"][1], p["accuracy"]["uniform"][1]) for p in pts]
        per_fw[f"{fw:g}"]["design_minus_uniform"] = dd
        per_fw[f"{fw:g}"]["design_crossing_read_noise"] = crossing(xs, dd, de)
    crossings = [v["crossing_read_noise"] for v in per_fw.values() if v["crossing_read_noise"]]
    boundary = {"axis": "read noise [e⁻] (at the full wells of the grid)",
                "method": "FDA optical vs uniform light",
                "value": crossings[0]["value"] if crossings else None,
                "uncertainty": crossings[0]["range"] if crossings else None,
                "per_full_well": {k: v["crossing_read_noise"] for k, v in per_fw.items()},
                "design_per_full_well": {k: v["design_crossing_read_noise"]
                                         for k, v in per_fw.items()},
                "multiplexing_gain_min": float(min(gains)),
                "multiplexing_gain_vanishes": bool(min(gains) < 1.0),
                "note": "the read noise where the optical FDA's accuracy falls to that of the "
                        "uniform pattern at the same budget (None: not within the grid)"}
    return {"grid": grid, "per_full_well": per_fw, "budget_t_fw": sc.budget,
            "r_ref": rd.r_ref, "boundary": boundary}

def map_cancellation(rd: Rendered, sc: StabilityConfig, *, log=lambda *a: None) -> dict:
    """(e): per ± pattern the predicted score SNR (capture model) against the measured one,
    at a read-noise-limited and a shot-noise-limited sensor."""
    rng = np.random.default_rng(sc.seed + 13)
    rows = []
    for label, sensor in (("read-noise-limited", Sensor(full_well=1e3, read_noise=32.0)),
                          ("shot-noise-limited", Sensor(full_well=1e5, read_noise=1.0))):
        noisy, clean = _scores_at(rd, sensor, sc.budget, rng, sc.draws, design=False)
        pred = _predicted_snr(rd, sensor, sc.budget)
        for tag in ("fda", "pca"):
            pairs = [p for p in rd.pairs if p.name.startswith(tag + "_")]
            for k, pair in enumerate(pairs):
                for side in ("optical", "digital"):
                    s = noisy[f"{tag}_{side}"][..., k]
                    c = clean[f"{tag}_{side}"][:, k]
                    per_draw = [c.std() / math.sqrt(np.mean((s[d] - c) ** 2))
                                for d in range(sc.draws)]
                    meas, se = mean_se(per_draw)
                    rows.append({"regime": label, "pattern": pair.name, "side": side,
                                 "images": pair.n_images if side == "optical" else rd.G.shape[1],
                                 "cancellation": round(pred[pair.name]["cancellation"], 3),
                                 "snr_predicted": round(pred[pair.name][side], 4),
                                 "snr_measured": round(meas, 4), "se": round(se, 4),
                                 "ratio": round(meas / pred[pair.name][side], 4)})
    worst = max(rows, key=lambda r: abs(r["ratio"] - 1))
    opt = [r for r in rows if r["side"] == "optical" and r["regime"] == "read-noise-limited"]
    low = min(opt, key=lambda r: r["snr_measured"])
    log(f"  (e) measured/predicted SNR within {abs(worst['ratio'] - 1):.3f} "
        f"(worst: {worst['pattern']} {worst['side']}, {worst['regime']})")
    return {"rows": rows, "boundary": {
        "axis": "± pattern (cancellation s⁺⟨g⁺⟩ + s⁻⟨g⁻⟩ over |⟨score⟩|)",
        "method": "optical ± pairs",
        "value": low["snr_measured"], "uncertainty": low["se"], "at": low["pattern"],
        "lowest_optical_snr": low,
        "model_worst_relative_deviation": round(abs(worst["ratio"] - 1), 4),
        "note": "the lowest score SNR of an optical ± pair (read-noise-limited sensor), and "
                "which pattern; the capture model predicts every measured SNR within "
                f"{100 * abs(worst['ratio'] - 1):.1f} %"}}
