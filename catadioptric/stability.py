"""Where each method fails: stability maps at a fixed photon budget (``catadioptric
stability``). Each map is a function that computes and returns its results with a
*boundary* — the parameter value where a method stops beating uniform light, loses more
than one point of its best accuracy, or where optical ≠ image-space beyond noise:

a. :func:`map_camera` — camera noise (read noise × full well) at a fixed budget: score SNR
   and accuracy, optical (noisy ± captures) against image-space (noisy basis captures, then
   G·w): the multiplexing gain, against the prediction of :mod:`catadioptric.simulator.capture`;
b. :func:`map_projector` — projector bit depth and a gamma mismatch: optical-score error and
   accuracy;
c. :func:`map_device` — object size and displacement from F on the device rung for three f
   and three α: distant-learned patterns through the device, and device-learned ones; the
   rung error that ``render --rung auto`` uses;
d. :func:`map_fda` — FDA conditioning: training pixels per class, near-duplicate channels,
   shrinkage γ and Ledoit–Wolf: accuracy and the stability of the loadings; why FDA with
   two images can fall below uniform light;
e. :func:`map_cancellation` — per ± pattern, the predicted noise gain of s⁺L⁺ − s⁻L⁻
   against the measured score SNR;
f. :func:`map_basis` — basis design (m, δ): band coverage, the truncation error of smooth
   patterns and the accuracy of each method against coverage;
g. :func:`map_clustering` — k-means restarts and seeds, unequal class sizes.

Camera noise is applied to rendered capture images: the scene is rendered once (two seeds,
whose difference gives the render noise, stated and checked against the camera noise), then
≥ 20 independent camera-noise draws give the error bars. Accuracy everywhere is k-means
(k = classes) on a fixed stratified half of the scored pixels, evaluated on the other half.
"""
from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from catadioptric.features import FDA, PCA
from catadioptric.features.evaluation import KMeansClassifier, cross_validated_accuracy
from catadioptric.features.optical import pattern_pairs
from catadioptric.simulator.capture import Sensor, capture, exposures, predicted_variance
from catadioptric.simulator.errors import InputError

from .stability_config import MAPS, StabilityConfig  # noqa: F401  (re-exported)


# ---------------------------------------------------------------------------------------
# shared data: the scene rendered once
# ---------------------------------------------------------------------------------------
@dataclasses.dataclass
class Rendered:
    setup: object
    G: np.ndarray  # (n, m) clean series over the scored pixels (mean of two renders)
    G_noise: np.ndarray  # (n, m) per-pixel render noise (std of the mean)
    U: np.ndarray  # (n,) uniform image over the scored pixels
    y: np.ndarray
    train: np.ndarray  # bool (n,): the k-means training half
    pairs: list  # FDA then PCA ± pairs
    parts: dict  # part name → clean rendered image (n,)
    parts_noise: dict  # part name → per-pixel render noise (std of the mean)
    r_ref: float
    describe: dict


def render_scene(cfg_scene, sc: StabilityConfig, *, log=lambda *a: None) -> Rendered:
    """The scene's series (one pass, two seeds), uniform image and FDA/PCA ± part images
    (per pattern, two seeds) at the map resolution."""
    from .workflow import DemoSettings, Renderers, build_setup
    cfg = {**cfg_scene, "camera": {**cfg_scene["camera"], "resolution": sc.resolution}}
    setup = build_setup(cfg, rung="distant")
    s = DemoSettings.from_scene(cfg_scene, series_spp=sc.series_spp, seed=sc.seed,
                                fda_shrinkage=sc.fda_shrinkage)
    rr = Renderers(setup, s)
    log(f"  rendering the series ({sc.resolution}² px, 2 × spp {s.series_spp // 2}) …")
    half = max(1, s.series_spp // 2)
    a = rr.series(sc.seed, half).render_basis()
    b = rr.series(sc.seed + 7919, half).render_basis()
    m = setup.mask
    Ga, Gb = (x.reshape(x.shape[0], -1).T[m] for x in (a, b))
    G = 0.5 * (Ga + Gb)
    y = setup.y
    U = rr.pattern(sc.seed, s.emitter_samples).render([_uniform()])[0].ravel()[m]
    fda = FDA(shrinkage=s.fda_shrinkage).fit(G, y)
    pca = PCA(n_components=3).fit(G)
    pairs = (pattern_pairs(fda.loadings_, setup.basis, prefix="fda_")
             + pattern_pairs(pca.loadings_, setup.basis, prefix="pca_"))
    log(f"  rendering {sum(p.n_images for p in pairs)} ± pattern images (2 seeds) …")
    ra = rr.pattern(sc.seed + 1, s.optical_emitter_samples, spp=max(1, s.optical_spp // 2))
    rb = rr.pattern(sc.seed + 2, s.optical_emitter_samples, spp=max(1, s.optical_spp // 2))
    parts_all = [p for pair in pairs for p in pair.patterns]
    ia = ra.render(parts_all)
    ib = rb.render(parts_all)
    parts = {p.name: 0.5 * (x.ravel()[m] + z.ravel()[m]) for p, x, z in zip(parts_all, ia, ib)}
    parts_noise = {p.name: np.abs(x.ravel()[m] - z.ravel()[m]) / 2
                   for p, x, z in zip(parts_all, ia, ib)}
    rng = np.random.default_rng(sc.seed)
    train = np.zeros(y.size, bool)
    for k in np.unique(y):
        idx = np.flatnonzero(y == k)
        train[rng.choice(idx, idx.size // 2, replace=False)] = True
    r_ref = float(np.percentile(U, 99))
    return Rendered(setup, G, np.abs(Ga - Gb) / 2, U, y, train, pairs, parts, parts_noise,
                    r_ref, {"resolution": sc.resolution, "series_spp": s.series_spp,
                            "optical": ra.describe(), "pixels": int(y.size),
                            "classes": list(setup.classes)})


def _uniform():
    from catadioptric.simulator.patterns import uniform_pattern
    return uniform_pattern()


def holdout_accuracy(scores, y, train, *, seed=0, n_init=4) -> float:
    """k-means (k = classes) fitted and matched on the training half, scored on the rest."""
    s = np.asarray(scores, dtype=float).reshape(len(y), -1)
    clf = KMeansClassifier(np.unique(y).size, seed=seed, n_init=n_init).fit(s[train], y[train])
    return float(np.mean(clf.predict(s[~train]) == y[~train]))


def _mean_se(values) -> tuple[float, float]:
    v = np.asarray(values, float)
    return float(v.mean()), float(v.std(ddof=1) / math.sqrt(v.size)) if v.size > 1 else 0.0


def crossing(xs, diff, diff_se, *, log_x=True):
    """Where ``diff(x)`` (with standard errors) changes sign: the interpolated x, with an
    uncertainty from where diff ± 1 SE crosses zero; None when it does not in the range."""
    xs, d, e = (np.asarray(v, float) for v in (xs, diff, diff_se))
    t = np.log(xs) if log_x else xs

    def cross(v):
        for i in range(len(v) - 1):
            if v[i] == 0:
                return t[i]
            if v[i] * v[i + 1] < 0:
                return t[i] + (t[i + 1] - t[i]) * v[i] / (v[i] - v[i + 1])
        return None
    c, lo, hi = cross(d), cross(d - e), cross(d + e)
    back = (np.exp if log_x else (lambda z: z))
    if c is None:
        return None
    ends = [back(v) for v in (lo, hi) if v is not None]
    return {"value": float(back(c)), "range": [float(min(ends + [back(c)])),
                                              float(max(ends + [back(c)]))]}


# ---------------------------------------------------------------------------------------
# (a) camera noise and (e) ± cancellation
# ---------------------------------------------------------------------------------------
def _scores_at(rd: Rendered, sensor: Sensor, budget: float, rng, draws: int):
    """Noisy captures at the budget → per method the scores (draws, n, l), and the clean
    scores."""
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
    for tag, pairs in (("fda", pairs_f), ("pca", pairs_p)):
        clean[f"{tag}_optical"] = np.stack([optical_clean(rd, p) for p in pairs], 1)
        clean[f"{tag}_digital"] = np.stack([rd.G @ p.weights for p in pairs], 1)
    return out, clean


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
                point["accuracy"][method] = _mean_se(acc)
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
                f"{point['accuracy']['uniform'][0]:.3f}, FDA optical "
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
    crossings = [v["crossing_read_noise"] for v in per_fw.values() if v["crossing_read_noise"]]
    boundary = {"axis": "read noise [e⁻] (at the full wells of the grid)",
                "method": "FDA optical vs uniform light",
                "value": crossings[0]["value"] if crossings else None,
                "uncertainty": crossings[0]["range"] if crossings else None,
                "per_full_well": {k: v["crossing_read_noise"] for k, v in per_fw.items()},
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
        noisy, clean = _scores_at(rd, sensor, sc.budget, rng, sc.draws)
        pred = _predicted_snr(rd, sensor, sc.budget)
        for tag in ("fda", "pca"):
            pairs = [p for p in rd.pairs if p.name.startswith(tag + "_")]
            for k, pair in enumerate(pairs):
                for side in ("optical", "digital"):
                    s = noisy[f"{tag}_{side}"][..., k]
                    c = clean[f"{tag}_{side}"][:, k]
                    per_draw = [c.std() / math.sqrt(np.mean((s[d] - c) ** 2))
                                for d in range(sc.draws)]
                    meas, se = _mean_se(per_draw)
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


# ---------------------------------------------------------------------------------------
# (b) projector
# ---------------------------------------------------------------------------------------
def projected_weights(w_part, scale, projector) -> np.ndarray:
    """What a projector model emits for a ± part: each cap's weight w/s in [0, 1] through
    the model, times s (the cap-level model: every projector pixel of a cap shows its
    weight)."""
    return scale * np.asarray(projector.emitted(np.asarray(w_part) / scale), dtype=np.float64)


def map_projector(rd: Rendered, sc: StabilityConfig, *, log=lambda *a: None) -> dict:
    """(b): optical-score error and accuracy against projector bits and gamma mismatch."""
    from catadioptric.simulator.camera import ProjectorModel

    def scores(projector):
        out = []
        for pair in rd.pairs:
            w = np.zeros(rd.G.shape[1])
            if pair.scale_pos > 0:
                w += projected_weights(pair.positive.weights, 1.0, projector) * pair.scale_pos
            if pair.scale_neg > 0:
                w -= projected_weights(pair.negative.weights, 1.0, projector) * pair.scale_neg
            out.append(rd.G @ w)
        return np.stack(out, 1)

    ideal = scores(ProjectorModel())
    # the render noise of an optical score (two seeds) is what "beyond noise" means here
    noise = {}
    for k, pair in enumerate(rd.pairs):
        var = sum((pair.scale_pos if p.name.endswith("+") else pair.scale_neg) ** 2
                  * rd.parts_noise[p.name] ** 2 for p in pair.patterns)
        noise[pair.name] = float(np.sqrt(np.mean(var)) / ideal[:, k].std())
    n_fda = sum(1 for p in rd.pairs if p.name.startswith("fda_"))

    def row(projector, **key):
        s = scores(projector)
        err = {p.name: float(np.sqrt(np.mean((s[:, k] - ideal[:, k]) ** 2)) / ideal[:, k].std())
               for k, p in enumerate(rd.pairs)}
        acc = holdout_accuracy(s[:, :n_fda], rd.y, rd.train)
        return {**key, "score_error": err, "max_score_error": max(err.values()),
                "accuracy_fda": acc}

    bits_rows = [row(ProjectorModel(gamma=sc.gamma, bits=b), bits=b) for b in sc.bits]
    gamma_rows = [row(ProjectorModel(gamma=sc.gamma, bits=0, true_gamma=sc.gamma * (1 + g)),
                      gamma_mismatch=g) for g in sc.gamma_mismatch]
    acc_ideal = holdout_accuracy(ideal[:, :n_fda], rd.y, rd.train)
    floor = max(noise.values())
    bit_bound = next((r["bits"] for r in sorted(bits_rows, key=lambda r: r["bits"])
                      if r["max_score_error"] <= floor), None)
    ok_gamma = [abs(r["gamma_mismatch"]) for r in gamma_rows if r["max_score_error"] <= floor]
    worse_g = [abs(r["gamma_mismatch"]) for r in gamma_rows if r["max_score_error"] > floor]
    log(f"  (b) bits: errors {[round(r['max_score_error'], 4) for r in bits_rows]}; render "
        f"noise {floor:.4f}; gamma: {[round(r['max_score_error'], 4) for r in gamma_rows]}")
    return {"bits": bits_rows, "gamma": gamma_rows, "assumed_gamma": sc.gamma,
            "render_noise_relative": noise, "accuracy_ideal": acc_ideal,
            "model": "cap-level: every projector pixel of a cap shows the cap's weight through "
                     "the projector model (exact for a projector that draws caps with hard "
                     "pixel edges; anti-aliased cap edges are not modelled)",
            "boundary": {"axis": "projector bits (assumed γ = 2.2, linearised)",
                         "method": "optical FDA/PCA scores",
                         "value": bit_bound, "uncertainty": 1 if bit_bound else None,
                         "gamma_mismatch_within_noise": max(ok_gamma) if ok_gamma else 0.0,
                         "gamma_mismatch_beyond_noise": min(worse_g) if worse_g else None,
                         "render_noise_floor": floor,
                         "note": "the fewest bits whose score error stays within the render "
                                 "noise of the optical scores; gamma: the largest mismatch "
                                 "within it"}}


# ---------------------------------------------------------------------------------------
# (c) the device: object size and displacement
# ---------------------------------------------------------------------------------------
def map_device(cfg_scene, sc: StabilityConfig, *, log=lambda *a: None) -> dict:
    """(c): per f and α, the device series against the distant one on disks of radius r at
    displacement d from F (the field is rendered once; a small object at d sees what the
    pixels at d see)."""
    from .workflow import DemoSettings, Renderers, build_setup
    from catadioptric.simulator.device import DeviceOptics
    from catadioptric.simulator.validation import scaled_optics
    from catadioptric.simulator.geometry import DeviceGeometry
    res = sc.device_resolution
    base = {**cfg_scene, "camera": {**cfg_scene["camera"], "resolution": res}}
    s = DemoSettings.from_scene(cfg_scene, seed=sc.seed, fda_shrinkage=sc.fda_shrinkage)
    obj = build_setup(base, rung="distant").obj
    rows, table = [], {}

    def pair(setup):
        """Two renders (two seeds) of the series: their mean and its per-pixel noise."""
        a, b = (Renderers(setup, s).series(seed, sc.device_spp).render_basis()
                for seed in (sc.seed, sc.seed + 7919))
        a, b = (x.reshape(x.shape[0], -1).T for x in (a, b))
        return 0.5 * (a + b), (a - b) / 2

    for f in sc.focal_lengths:
        g = DeviceGeometry(focal_length_mm=f, hole_radius_mm=base["device"]["hole_radius_mm"])
        # the distant rung of the same f: the band, and so the basis, depends on f
        dcfg = {**base, "device": {**base["device"], "focal_length_mm": f}}
        dist = build_setup(dcfg, rung="distant", obj=obj)
        A, A_noise = pair(dist)
        pts = dist.scene.pixel_points(1)[:, :, 0, :].reshape(-1, 2)
        for a in sc.alphas:
            optics = dict(DeviceOptics.from_dict(base["optics"]).to_dict())
            optics.update(scaled_optics(DeviceOptics(**optics), g).to_dict())
            optics["mirror_alpha"] = a
            cfg = {**dcfg, "optics": optics}
            dev = build_setup(cfg, rung="device", obj=obj)
            t0 = time.perf_counter()
            B, B_noise = pair(dev)
            secs = (time.perf_counter() - t0) / 2
            lab = dev.labels.ravel()
            for d in sc.displacements_mm:
                for r in sc.radii_mm:
                    if d + r > 0.5 * base["camera"]["field_mm"] + 1e-9:
                        continue
                    sel = (np.hypot(pts[:, 0] - d, pts[:, 1]) <= r) & (lab >= 0)
                    y = lab[sel].astype(int)
                    if np.unique(y).size < 2 or np.bincount(y).min() < 4:
                        continue
                    Xd, Xv = A[sel], B[sel]
                    # the relative RMS difference, and the part of it that is not the render
                    # noise of the two means (removed in quadrature)
                    norm = np.mean(Xd ** 2)
                    raw = float(np.sqrt(np.mean((Xv - Xd) ** 2) / norm))
                    noise = float(np.sqrt((np.mean(A_noise[sel] ** 2)
                                           + np.mean(B_noise[sel] ** 2)) / norm))
                    err = float(np.sqrt(max(raw ** 2 - noise ** 2, 0.0)))
                    folds = max(2, min(5, int(np.bincount(y)[np.bincount(y) > 0].min())))
                    fda_d = FDA(shrinkage=s.fda_shrinkage).fit(Xd, y)
                    acc_transfer = cross_validated_accuracy(
                        Xv, y, lambda X, yy, w=fda_d.loadings_: (lambda Z: Z @ w),
                        n_splits=folds, seed=sc.seed)
                    acc_device = cross_validated_accuracy(
                        Xv, y, lambda X, yy: FDA(shrinkage=s.fda_shrinkage).fit(X, yy).transform,
                        n_splits=folds, seed=sc.seed)
                    acc_distant = cross_validated_accuracy(
                        Xd, y, lambda X, yy: FDA(shrinkage=s.fda_shrinkage).fit(X, yy).transform,
                        n_splits=folds, seed=sc.seed)
                    rows.append({"focal_length_mm": f, "alpha": a, "radius_mm": r,
                                 "displacement_mm": d, "pixels": int(sel.sum()),
                                 "series_relative_rms": round(err, 4),
                                 "series_relative_rms_raw": round(raw, 4),
                                 "render_noise": round(noise, 4),
                                 "accuracy_distant_patterns_on_device": round(acc_transfer, 4),
                                 "accuracy_device_patterns": round(acc_device, 4),
                                 "accuracy_distant_rung": round(acc_distant, 4),
                                 "se": round(math.sqrt(max(acc_device * (1 - acc_device), 1e-9)
                                                       / y.size), 4),
                                 "series_seconds": round(secs, 1)})
                    if d == 0:
                        table.setdefault(f"{f:g}", {}).setdefault(f"{a:g}", {})[f"{r:g}"] = err
            log(f"  (c) f {f:g} mm, α {a:g}: "
                + ", ".join(f"r {x['radius_mm']:g}/d {x['displacement_mm']:g}: err "
                            f"{x['series_relative_rms']:.3f}" for x in rows
                            if x["focal_length_mm"] == f and x["alpha"] == a))
    # boundary: at d = 0, the radius where distant-learned patterns lose > 1 point against
    # patterns learned on the device (default f and α where present)
    f0, a0 = base["device"]["focal_length_mm"], DeviceOptics.from_dict(base["optics"]).mirror_alpha
    near = [r for r in rows if r["displacement_mm"] == 0]
    pick = [r for r in near if r["focal_length_mm"] == f0 and r["alpha"] == a0] or near
    pick = sorted(pick, key=lambda r: r["radius_mm"])
    loss = [r["accuracy_device_patterns"] - r["accuracy_distant_patterns_on_device"] - 0.01
            for r in pick]
    cross = crossing([r["radius_mm"] for r in pick], loss, [r["se"] for r in pick],
                     log_x=False) if len(pick) > 1 else None
    first_bad = next((r["radius_mm"] for r, v in zip(pick, loss) if v > 0), None)
    return {"rows": rows, "rung_error_table": table, "resolution": res, "spp": sc.device_spp,
            "method": "fields rendered once per (f, α) (two seeds each), evaluated on disks of "
                      "radius r around (d, 0): a small object displaced by d sees what those "
                      "pixels see; series_relative_rms is the device-vs-distant difference "
                      "with the render noise of both removed in quadrature",
            "boundary": {"axis": "object radius [mm] at F", "method":
                         "FDA learned on the distant rung, applied through the device",
                         "value": cross["value"] if cross else first_bad,
                         "uncertainty": cross["range"] if cross else None,
                         "focal_length_mm": pick[0]["focal_length_mm"] if pick else None,
                         "alpha": pick[0]["alpha"] if pick else None,
                         "note": "the radius beyond which distant-learned patterns lose more "
                                 "than 1 point against patterns learned on the device itself"}}


# ---------------------------------------------------------------------------------------
# (d) FDA conditioning, (g) clustering
# ---------------------------------------------------------------------------------------
def subspace_angle_deg(A, B) -> float:
    """Largest principal angle between the column spaces of A and B [deg]."""
    qa, _ = np.linalg.qr(A)
    qb, _ = np.linalg.qr(B)
    s = np.linalg.svd(qa.T @ qb, compute_uv=False)
    return float(np.degrees(np.arccos(np.clip(s.min(), -1, 1))))


def map_fda(rd: Rendered, sc: StabilityConfig, *, log=lambda *a: None) -> dict:
    """(d): FDA's accuracy and loading stability against its conditioning."""
    from sklearn.discriminant_analysis import LinearDiscriminantAnalysis
    G, y, train = rd.G, rd.y, rd.train
    rng = np.random.default_rng(sc.seed + 17)
    classes = np.unique(y)

    def fit_eval(X, fitter, n_per_class, reps=5):
        """Fits on ``reps`` random training subsets (n pixels per class, or — n = 0 — a
        random half of the training pixels): the accuracy and the median angle between
        the subspaces of two fits (how stable the loadings are)."""
        accs, loads = [], []
        for rep in range(reps):
            idx = np.flatnonzero(train)
            if n_per_class:
                idx = np.concatenate([rng.choice(idx[y[idx] == c], min(n_per_class,
                                                 int(np.sum(y[idx] == c))), replace=False)
                                      for c in classes])
            else:
                idx = np.concatenate([rng.choice(idx[y[idx] == c],
                                                 max(2, int(np.sum(y[idx] == c)) // 2),
                                                 replace=False) for c in classes])
            W = fitter(X[idx], y[idx])
            loads.append(W)
            accs.append(holdout_accuracy(X @ W, y, train, seed=rep))
        angles = [subspace_angle_deg(loads[i], loads[j]) for i in range(len(loads))
                  for j in range(i + 1, len(loads))]
        m, e = _mean_se(accs)
        return {"accuracy": round(m, 4), "se": round(e, 4),
                "loading_angle_deg": round(float(np.median(angles)), 3) if angles else 0.0}

    def ours(g):
        return lambda X, yy: FDA(shrinkage=g).fit(X, yy).loadings_

    def ledoit_wolf(X, yy):
        lda = LinearDiscriminantAnalysis(solver="eigen", shrinkage="auto").fit(X, yy)
        return lda.scalings_[:, :classes.size - 1]

    by_n = [{"train_per_class": n or "half", **fit_eval(G, ours(sc.fda_shrinkage), n)}
            for n in sc.train_per_class]
    by_g = [{"shrinkage": g, **fit_eval(G, ours(g), 0)} for g in sc.shrinkage]
    by_g.append({"shrinkage": "Ledoit-Wolf (scikit-learn)", **fit_eval(G, ledoit_wolf, 0)})
    dup = []
    for k in sc.duplicates:
        X = G
        if k:
            cols = rng.choice(G.shape[1], k)
            X = np.concatenate([G, G[:, cols] * (1 + 1e-3 * rng.standard_normal((1, k)))
                                + 1e-4 * G.std() * rng.standard_normal((G.shape[0], k))], 1)
        for g in (0.0, sc.fda_shrinkage):
            dup.append({"duplicates": k, "shrinkage": g, **fit_eval(X, ours(g), 0)})
    log(f"  (d) training pixels: {[(r['train_per_class'], r['accuracy']) for r in by_n]}")
    # why FDA with one discriminant (2 images) can fall below uniform light
    why = _fda1_vs_uniform(rd, sc.fda_shrinkage)
    best = max(r["accuracy"] for r in by_n)
    ok = [r for r in by_n if r["accuracy"] >= best - 0.01]
    smallest = min((r["train_per_class"] for r in ok if r["train_per_class"] != "half"),
                   default="half")
    return {"train_per_class": by_n, "shrinkage": by_g, "duplicates": dup,
            "fda_1_vs_uniform": why,
            "boundary": {"axis": f"training pixels per class (γ = {sc.fda_shrinkage:g})", "method": "FDA",
                         "value": smallest, "uncertainty": None,
                         "note": "the fewest training pixels per class within 1 point of "
                                 "FDA's best accuracy"}}


def _fda1_vs_uniform(rd: Rendered, shrinkage: float) -> dict:
    """Per-class recall, Fisher ratio and share of pixels: uniform light against the first
    FDA discriminant alone (1 pair: 2 images)."""
    y, train = rd.y, rd.train
    fda = FDA(shrinkage=shrinkage).fit(rd.G[train], y[train])
    w1 = fda.loadings_[:, :1]

    def stats(s):
        s = np.asarray(s, float).reshape(-1, 1)
        clf = KMeansClassifier(np.unique(y).size, seed=0).fit(s[train], y[train])
        pred = clf.predict(s[~train])
        yt = y[~train]
        recall = {rd.setup.classes[k]: round(float(np.mean(pred[yt == k] == k)), 4)
                  for k in np.unique(y)}
        means = np.array([s[y == k].mean() for k in np.unique(y)])
        within = np.mean([s[y == k].var() for k in np.unique(y)])
        pairs = {f"{rd.setup.classes[i]}/{rd.setup.classes[j]}": round(
            float((means[i] - means[j]) ** 2 / within), 2)
            for i in range(len(means)) for j in range(i + 1, len(means))}
        return {"accuracy": round(float(np.mean(pred == yt)), 4), "recall": recall,
                "pairwise_fisher_ratio": pairs}
    share = {rd.setup.classes[k]: round(float(np.mean(y == k)), 4) for k in np.unique(y)}
    u, f1 = stats(rd.U), stats(rd.G @ w1)
    return {"uniform": u, "fda_1": f1, "class_share": share,
            "explanation": "FDA's first discriminant maximises the between-class scatter "
                           "weighted by class size over the pooled within-class scatter: it "
                           "favours separating the class pair that dominates that sum, while "
                           "k-means accuracy counts pixels. Where uniform light already "
                           "separates the majority class from the others and one discriminant "
                           "cannot separate all pairs, the 1-D FDA score merges a pair that "
                           "brightness separates (compare the recalls and pairwise Fisher "
                           "ratios above); the second discriminant restores it."}


def map_clustering(rd: Rendered, sc: StabilityConfig, *, log=lambda *a: None) -> dict:
    """(g): the spread of k-means accuracy over restarts and seeds, and unequal class
    sizes."""
    y, train = rd.y, rd.train
    fda = FDA(shrinkage=sc.fda_shrinkage).fit(rd.G[train], y[train])
    S = rd.G @ fda.loadings_
    inits = []
    for n_init in sc.kmeans_init:
        accs = [holdout_accuracy(S, y, train, seed=s, n_init=n_init)
                for s in range(sc.kmeans_seeds)]
        inits.append({"n_init": n_init, "min": round(min(accs), 4),
                      "median": round(float(np.median(accs)), 4), "max": round(max(accs), 4),
                      "spread": round(max(accs) - min(accs), 4)})
    counts = np.bincount(y)
    major, minor = int(np.argmax(counts)), int(np.argmin(counts))
    rng = np.random.default_rng(sc.seed + 19)
    imb = []
    for ratio in sc.imbalance:
        # every other class subsampled to the smallest of them (so that they are equal),
        # the minority class to 1/ratio of that: others : minority = ratio
        others = [k for k in np.unique(y) if k != minor]
        n_other = int(min(counts[k] for k in others))
        n_min = max(5, int(round(n_other / ratio)))
        keep = np.zeros(y.size, bool)
        for k in others:
            keep[rng.choice(np.flatnonzero(y == k), n_other, replace=False)] = True
        idx = np.flatnonzero(y == minor)
        keep[rng.choice(idx, min(n_min, idx.size), replace=False)] = True
        yy, tt, ss = y[keep], train[keep], S[keep]
        rec, accs = [], []
        for s in range(5):
            clf = KMeansClassifier(np.unique(yy).size, seed=s).fit(ss[tt], yy[tt])
            pred = clf.predict(ss[~tt])
            accs.append(float(np.mean(pred == yy[~tt])))
            rec.append(float(np.mean(pred[yy[~tt] == minor] == minor)))
        imb.append({"ratio": ratio, "minority_pixels": int(min(n_min, idx.size)),
                    "accuracy": round(float(np.mean(accs)), 4),
                    "minority_recall": round(float(np.mean(rec)), 4),
                    "minority_recall_se": round(float(np.std(rec, ddof=1) / math.sqrt(5)), 4)})
    xs = [r["ratio"] for r in imb]
    d = [r["minority_recall"] - 0.5 for r in imb]
    e = [max(r["minority_recall_se"], 1e-3) for r in imb]
    cross = crossing(xs, d, e) if len(xs) > 1 else None
    log(f"  (g) restarts: {[(r['n_init'], r['spread']) for r in inits]}; imbalance: "
        f"{[(r['ratio'], r['minority_recall']) for r in imb]}")
    return {"restarts": inits, "imbalance": imb,
            "minority_class": rd.setup.classes[minor], "majority_class": rd.setup.classes[major],
            "boundary": {"axis": "class-size ratio (others : minority)",
                         "method": "k-means on the FDA scores",
                         "value": cross["value"] if cross else None,
                         "uncertainty": cross["range"] if cross else None,
                         "restart_spread_n_init_1": inits[0]["spread"],
                         "note": "the ratio at which k-means recovers less than half of the "
                                 "minority class (None: not within the grid)"}}


# ---------------------------------------------------------------------------------------
# (f) basis design
# ---------------------------------------------------------------------------------------
def band_coverage(basis, n: int = 20000) -> float:
    """Fraction of the band's solid angle inside at least one cap."""
    from catadioptric.simulator.patterns import fibonacci_band
    th, ph = fibonacci_band(n, basis.theta_min, basis.theta_max)
    return float(np.mean(basis.membership(th, ph).any(-1)))


SMOOTH_PATTERNS = {
    "cos²θ": lambda th, ph: np.cos(th) ** 2,
    "cos θ": lambda th, ph: np.cos(th),
    "sin θ·cos φ (a tilt)": lambda th, ph: 1 + np.sin(th) * np.cos(ph),
    "1 + cos 2φ·sin²θ": lambda th, ph: 1 + np.cos(2 * ph) * np.sin(th) ** 2,
}


def truncation_error(basis, pattern, n: int = 20000) -> float:
    """Relative RMS (over solid angle) of the best approximation of a pattern by the caps
    (least squares over the band)."""
    from catadioptric.simulator.patterns import fibonacci_band
    th, ph = fibonacci_band(n, basis.theta_min, basis.theta_max)
    A = basis.membership(th, ph).astype(float)
    L = pattern(th, ph)
    w, *_ = np.linalg.lstsq(A, L, rcond=None)
    return float(np.sqrt(np.mean((A @ w - L) ** 2) / np.mean(L ** 2)))


def map_basis(cfg_scene, sc: StabilityConfig, *, log=lambda *a: None) -> dict:
    """(f): per (m, δ), band coverage, truncation error of smooth patterns, accuracy of
    uniform, FDA, PCA (3), the first 4 forward-selected images, all basis images."""
    from .workflow import DemoSettings, Renderers, build_setup, method_accuracies
    rows = []
    s = DemoSettings.from_scene(cfg_scene, seed=sc.seed, fda_shrinkage=sc.fda_shrinkage)
    U = None
    for m, delta in sc.basis_configs:
        cfg = {**cfg_scene, "basis": {"m": m, "delta_deg": delta},
               "camera": {**cfg_scene["camera"], "resolution": sc.basis_resolution}}
        st = build_setup(cfg, rung="distant")
        G = Renderers(st, s).series(sc.seed, sc.basis_spp).render_basis()
        X = G.reshape(m, -1).T[st.mask]
        y = st.y
        if U is None:
            U = Renderers(st, s).pattern(sc.seed, 16).render([_uniform()])[0].ravel()[st.mask]
        cv = dict(n_splits=max(2, min(5, int(np.bincount(y).min()))), seed=sc.seed)
        acc = method_accuracies(X, y, U, shrinkage=sc.fda_shrinkage, **cv)
        acc["basis_all"] = cross_validated_accuracy(X, y, lambda A, b: (lambda Z: Z), **cv)
        b = st.basis
        rows.append({"m": m, "delta_deg": delta, "coverage": round(band_coverage(b), 4),
                     "overlapping": b.overlapping,
                     "truncation_error": {k: round(truncation_error(b, f), 4)
                                          for k, f in SMOOTH_PATTERNS.items()},
                     "accuracy": {k: round(v, 4) for k, v in acc.items()},
                     "se": round(math.sqrt(0.25 / y.size), 4)})
        log(f"  (f) m {m}, δ {delta:g}°: coverage {rows[-1]['coverage']:.2f}, FDA "
            f"{acc['fda']:.3f}, truncation(cos²θ) {rows[-1]['truncation_error']['cos²θ']:.3f}")
    best = max(r["accuracy"]["fda"] for r in rows)
    srt = sorted(rows, key=lambda r: r["coverage"])
    ok = [r for r in srt if r["accuracy"]["fda"] >= best - 0.01]
    return {"rows": rows, "smooth_patterns": list(SMOOTH_PATTERNS),
            "boundary": {"axis": "band coverage (fraction of the band's solid angle)",
                         "method": "FDA",
                         "value": ok[0]["coverage"] if ok else None,
                         "uncertainty": None, "at": {"m": ok[0]["m"], "delta_deg":
                                                     ok[0]["delta_deg"]} if ok else None,
                         "note": "the smallest coverage on the grid within 1 point of FDA's "
                                 "best accuracy"}}


# ---------------------------------------------------------------------------------------
# all maps
# ---------------------------------------------------------------------------------------
def run_stability(cfg_scene: dict, sc: StabilityConfig, *, log=lambda *a: None) -> dict:
    """Every requested map; returns ``{"maps": {letter: results}, "boundaries": …}``."""
    sc.check()
    t_all = time.perf_counter()
    out, timings = {}, {}
    rd = None
    if set(sc.maps) & set("abdeg"):
        t0 = time.perf_counter()
        log("rendering the scene once …")
        rd = render_scene(cfg_scene, sc, log=log)
        timings["render"] = round(time.perf_counter() - t0, 1)
        out["render"] = rd.describe
        # the render noise must be well below the camera noise of the grid
        sensor = Sensor(full_well=max(sc.full_well), read_noise=min(sc.read_noise))
        cam = math.sqrt(np.mean(predicted_variance(rd.U, t=exposures(1, sc.budget),
                                                   sensor=sensor, r_ref=rd.r_ref)))
        series_cam = math.sqrt(np.mean(predicted_variance(
            rd.G[:, 0], t=exposures(rd.G.shape[1], sc.budget), sensor=sensor, r_ref=rd.r_ref)))
        render = float(np.sqrt(np.mean(rd.G_noise[:, 0] ** 2)))
        out["render"]["render_vs_camera_noise"] = {
            "series_render_noise": render, "series_camera_noise_least": series_cam,
            "ratio": render / series_cam, "uniform_camera_noise_least": cam,
            "ok": bool(render < 0.5 * series_cam)}
    steps = {"a": lambda: map_camera(rd, sc, log=log), "b": lambda: map_projector(rd, sc, log=log),
             "c": lambda: map_device(cfg_scene, sc, log=log),
             "d": lambda: map_fda(rd, sc, log=log),
             "e": lambda: map_cancellation(rd, sc, log=log),
             "f": lambda: map_basis(cfg_scene, sc, log=log),
             "g": lambda: map_clustering(rd, sc, log=log)}
    for letter in MAPS:
        if letter in sc.maps:
            t0 = time.perf_counter()
            log(f"map ({letter}) …")
            out[letter] = steps[letter]()
            timings[letter] = round(time.perf_counter() - t0, 1)
    timings["total"] = round(time.perf_counter() - t_all, 1)
    return {"maps": {k: v for k, v in out.items() if k in MAPS},
            "render": out.get("render"),
            "boundaries": {k: v["boundary"] for k, v in out.items() if k in MAPS},
            "config": dataclasses.asdict(sc), "timings_s": timings}
