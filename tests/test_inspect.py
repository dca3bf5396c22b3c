"""A weights file applied as an inspection line applies it (catadioptric.pipeline.inspection, the
capture model recorded and replayed in catadioptric.pipeline.pattern_files, the recorded
classifiers of features.evaluation), against independent oracles: the scikit-learn
objects the classifiers were recorded from, the design estimator's own ``transform``,
direct linear algebra on the weights, the closed forms of the projector's levels, of the
frames a capture needs and of the capture noise, and the budget studies' own capture
function. No rendering: the "rendered" captures are the linear images G·p."""
import math

import numpy as np
import pytest

from catadioptric.features.design import PatternDesign, reference_radiance
from catadioptric.features.evaluation import (
    KMeansClassifier,
    _linear_classifier,
    accuracy_report,
    record_classifiers,
    recorded_predict,
)
from catadioptric.pipeline.inspection import check_classes, classify, file_plan, image_features, recorded_classifier, series_features, simulate_captures
from catadioptric.pipeline.pattern_files import capture_model_record, replay_capture_model
from catadioptric.simulator.capture.budget import Sensor, capture, frames_needed
from catadioptric.simulator.capture.camera import CameraModel, ProjectorModel
from catadioptric.simulator.errors import InputError
from catadioptric.simulator.optics.geometry import DeviceGeometry
from catadioptric.simulator.optics.patterns import BasisPatterns

M_BASIS = 8
H, W = 50, 60  # the fake images: H·W = 3000 pixels, the rows of X


# ---------------------------------------------------------------------------------------
# shared synthetic data: a labelled basis series X (n × m) and a design fitted on it
# ---------------------------------------------------------------------------------------
def _labelled_series(n=H * W, m=M_BASIS, seed=0):
    """Three classes of non-negative pixel rows (a basis series' G), interleaved."""
    rng = np.random.default_rng(seed)
    y = np.arange(n) % 3
    means = 0.5 + 2.0 * rng.random((3, m))
    X = np.abs(means[y] + 0.35 * rng.standard_normal((n, m)))
    return X, y


@pytest.fixture(scope="module")
def basis():
    b = BasisPatterns.regular(DeviceGeometry(), m=M_BASIS, delta_deg=10.0)
    assert not b.overlapping  # so a pattern's peak radiance is its largest weight
    return b


@pytest.fixture(scope="module")
def series():
    return _labelled_series()


@pytest.fixture(scope="module")
def design(series):
    """(estimator, info): a 2-capture design without a projector model, and its weights
    file's info exactly as ``catadioptric design`` writes it (no capture model)."""
    X, y = series
    est = PatternDesign(captures=2, budget=60, r_ref=reference_radiance(X), seed=0).fit(X, y)
    names = [f"design_{i + 1}" for i in range(est.patterns_.shape[1])]
    info = {"weights": est.patterns_.T.tolist(), "names": names, "scale_rows": False,
            "combination": est.combination_.tolist()}
    return est, info


SENSOR = Sensor(full_well=1e4, read_noise=8.0, adc_bits=12)
PROJECTOR = ProjectorModel(gamma=2.2, bits=8)


def _shown_closed_form(P, gamma=2.2, bits=8):
    """The projector's output for requests P: drive P^(1/γ) quantised to 2^bits − 1
    levels, emitted as drive^γ (the linearised projector, written out)."""
    q = 2 ** bits - 1
    return (np.round(np.clip(P, 0, 1) ** (1 / gamma) * q) / q) ** gamma


@pytest.fixture(scope="module")
def modelled(series):
    """(est, info, record, r_ref): a design for an 8-bit γ 2.2 projector at 60 t_FW with
    its capture model recorded as ``design`` records it."""
    X, y = series
    r_ref = reference_radiance(X)
    est = PatternDesign(captures=2, budget=60, r_ref=r_ref, projector=PROJECTOR,
                        seed=0).fit(X, y)
    names = ["design_1", "design_2"]
    record = capture_model_record(est.patterns_, names, X, sensor=SENSOR, budget=60,
                                  r_ref=r_ref, projector=PROJECTOR,
                                  sources={"sensor": "t", "projector": "t"})
    info = {"weights": est.patterns_.T.tolist(), "names": names, "scale_rows": False,
            "combination": est.combination_.tolist(), "capture_model": record}
    return est, info, record, r_ref


# ---------------------------------------------------------------------------------------
# 1. the recorded classifiers predict as the scikit-learn objects they were recorded from
# ---------------------------------------------------------------------------------------
def _blobs(labels, *, l=2, n_per=400, seed=0):
    """Gaussian classes in l dimensions that overlap (so the decision boundaries matter)."""
    rng = np.random.default_rng(seed)
    centres = rng.normal(0.0, 2.5, (len(labels), l))
    idx = np.repeat(np.arange(len(labels)), n_per)
    F = centres[idx] + rng.standard_normal((idx.size, l))
    return F, np.asarray(labels)[idx], centres


@pytest.mark.parametrize("labels, l", [((0, 1), 2), ((3, 7), 3), ((0, 1, 2), 2),
                                       ((0, 2, 5), 3)])
def test_recorded_classifiers_predict_as_scikit_learn(labels, l):
    """On 6000 new points spread over the whole box around the classes (boundary regions
    included), the recorded k-means (nearest recorded centre) and linear classifier
    (standardisation + logistic regression, two classes: one decision value) give exactly
    the labels of KMeansClassifier(k, seed).predict and the scikit-learn pipeline's
    predict; labels need not be 0..c−1."""
    F, y, centres = _blobs(labels, l=l, seed=len(labels) + l)
    rec = record_classifiers(F, y, seed=3)
    assert rec["labels"] == sorted(labels) and rec["features"] == l
    km = KMeansClassifier(len(labels), seed=3).fit(F, y)
    lin = _linear_classifier(3).fit(F, y)
    rng = np.random.default_rng(11)
    lo, hi = centres.min(0) - 3, centres.max(0) + 3
    new = lo + (hi - lo) * rng.random((6000, l))
    p_km, p_lin = recorded_predict(rec, new, "kmeans"), recorded_predict(rec, new, "linear")
    assert np.array_equal(p_km, km.predict(new))
    assert np.array_equal(p_lin, lin.predict(new))
    # the comparison has teeth: every class is predicted somewhere, and the two
    # classifiers' boundaries differ (so the k-means record is not the linear one)
    assert set(p_km) == set(labels) and set(p_lin) == set(labels)
    assert np.any(p_km != p_lin)


def test_accuracy_report_binomial_se_and_class_names():
    """Accuracy and per-class recall against counts taken in a plain loop; SE the
    Agresti–Coull √(p̃(1−p̃)/(n+4)), p̃ = (hits + 2)/(n + 4), with n the pixels each share
    is of (the binomial √(p(1−p)/n) away from 0 and 1, and > 0 at them); keys are the class
    names (label → name)."""
    rng = np.random.default_rng(4)
    y = rng.choice([0, 1, 2], size=1237, p=[0.6, 0.3, 0.1])
    pred = {"kmeans": np.where(rng.random(y.size) < 0.8, y, rng.integers(0, 3, y.size)),
            "linear": np.where(rng.random(y.size) < 0.6, y, (y + 1) % 3)}
    names = ["copper", "solder", "fr4"]
    r = accuracy_report(y, pred, classes=names)
    assert r["pixels"] == y.size
    assert r["pixels_per_class"] == {nm: sum(1 for v in y if v == c)
                                     for c, nm in enumerate(names)}
    for clf, p in pred.items():
        hits = sum(1 for a, b in zip(y, p) if a == b)
        acc = hits / y.size
        assert r["accuracy"][clf]["value"] == pytest.approx(acc, abs=5e-5)
        q = (hits + 2) / (y.size + 4)
        assert r["accuracy"][clf]["se"] == pytest.approx(math.sqrt(q * (1 - q) / (y.size + 4)),
                                                         abs=5e-5)
        assert r["accuracy"][clf]["se"] == pytest.approx(math.sqrt(acc * (1 - acc) / y.size),
                                                         rel=0.02)
        assert set(r["recall"][clf]) == set(names)
        for c, nm in enumerate(names):
            n_c = sum(1 for v in y if v == c)
            rc = sum(1 for a, b in zip(y, p) if a == c and b == c) / n_c
            assert r["recall"][clf][nm]["value"] == pytest.approx(rc, abs=5e-5)
            hc = sum(1 for a, b in zip(y, p) if a == c and b == c)
            qc = (hc + 2) / (n_c + 4)
            assert r["recall"][clf][nm]["se"] == pytest.approx(
                math.sqrt(qc * (1 - qc) / (n_c + 4)), abs=5e-5)
    # without names: the labels as strings
    assert set(accuracy_report(y, pred)["recall"]["kmeans"]) == {"0", "1", "2"}
    # every pixel right: a share of 1, whose SE is not 0 (≈ 1.4/n for n = 1237)
    perfect = accuracy_report(y, {"kmeans": y.copy()})["accuracy"]["kmeans"]
    assert perfect["value"] == 1.0 and 0.0008 < perfect["se"] < 0.0020


# ---------------------------------------------------------------------------------------
# 2. one capture model: CameraModel.at_budget draws what the budget studies draw
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("fw, rn, bits, t, many", [
    (1e4, 0.0, 0, 0.3, False),  # one frame, shot noise only, no ADC
    (1e4, 8.0, 12, 0.3, False),  # one frame, read noise and ADC
    (1e4, 8.0, 12, 6.0, True),  # several frames
    (2e3, 0.0, 0, 6.0, True),  # several frames, no read noise, no ADC
    (2e3, 3.0, 10, 25.0, True),
])
def test_camera_at_budget_draws_as_the_budget_capture(fw, rn, bits, t, many):
    """Same seed, same draws: the render's camera at the budget (exposure t/R_ref, the
    frames the brightest pixel needs) against simulator.capture.budget.capture, to float32
    precision (rtol 1e-6, atol 1e-6·R_ref for values near 0)."""
    sensor = Sensor(full_well=fw, read_noise=rn, adc_bits=bits)
    r_ref = 2.5
    R = 3.0 * np.random.default_rng(0).random((40, 50))
    n = frames_needed(float(R.max()), t, sensor, r_ref)
    assert (n > 1) == many
    cam = CameraModel.at_budget(sensor, t=t, r_ref=r_ref, frames=n)
    a = cam.capture(R, np.random.default_rng(5)).astype(np.float64)
    b = capture(R, t=t, sensor=sensor, r_ref=r_ref, rng=np.random.default_rng(5))[0]
    assert np.allclose(a, b, rtol=1e-6, atol=1e-6 * r_ref)
    # the draws are noisy (so the agreement is the draws', not two noiseless copies)
    other = capture(R, t=t, sensor=sensor, r_ref=r_ref, rng=np.random.default_rng(6))[0]
    assert not np.allclose(a, other, rtol=1e-3)


@pytest.mark.parametrize("frames", [1, 4])
def test_camera_read_noise_in_electrons_statistics(frames):
    """Radiance L at exposure t (signal L·t, full scale = FW e⁻) in n frames, read noise
    σ_e [e⁻ RMS per frame]: mean L and variance L/(t·FW) + n·(σ_e/FW)²/t² (Poisson on the
    summed electrons, n independent Gaussian reads). 10⁶ pixels: the sample variance's
    relative standard error is √(2/N) ≈ 0.14 % (the Poisson's excess kurtosis 1/λ adds
    nothing at λ ≈ 1000 e⁻); tolerance 1 % (7 SE). The read term is 40–60 % of the total,
    so a σ taken in signal units or a missing factor n fails by far more."""
    L, t, fw, se = 0.5, 2.0, 1000.0, 20.0
    cam = CameraModel(exposure=t, full_well=fw, read_noise_e=se, frames=frames)
    img = cam.capture(np.full((1000, 1000), L), np.random.default_rng(1)).astype(np.float64)
    expected = L / (t * fw) + frames * (se / fw) ** 2 / t ** 2
    assert img.mean() == pytest.approx(L, abs=5 * math.sqrt(expected / img.size))
    assert img.var() == pytest.approx(expected, rel=0.01)


# ---------------------------------------------------------------------------------------
# 3. read noise is in e⁻: it needs a full well, and the old key is refused
# ---------------------------------------------------------------------------------------
def test_read_noise_needs_a_full_well():
    with pytest.raises(InputError, match="full well"):
        CameraModel(read_noise_e=5, full_well=0)


def test_scene_file_old_read_noise_key_is_refused(tmp_path):
    from catadioptric.pipeline.settings import load_scene_config
    old = tmp_path / "old.toml"
    old.write_text("[camera]\nread_noise = 0.001\n")
    with pytest.raises(InputError, match="read_noise_e"):
        load_scene_config(str(old))
    # the new key, in e⁻, is read as it is
    new = tmp_path / "new.toml"
    new.write_text("[camera]\nfull_well = 1000\nread_noise_e = 5\n")
    cam = load_scene_config(str(new)).camera.model()
    assert cam.read_noise_e == 5.0 and cam.full_well == 1000.0


# ---------------------------------------------------------------------------------------
# 4. the file's captures combined as it defines them are the design's features
# ---------------------------------------------------------------------------------------
def test_file_plan_of_a_design_is_its_transform(series, design, basis):
    """X·P·M (the captures' patterns, their coefficients times the combination) equals the
    estimator's own transform X·loadings_; the captures are the rows as designed."""
    X, _ = series
    est, info = design
    P, M, names = file_plan(info, basis)
    assert names == info["names"]
    assert np.allclose(P, est.patterns_, rtol=0, atol=1e-12)
    assert np.allclose(X @ P @ M, est.transform(X), rtol=1e-10, atol=1e-10)


def test_file_plan_of_signed_weights_is_the_weights(series, basis):
    """A fit's weights (one signed row, one non-negative row, rows scaled into the
    projector range): every part in [0, 1] peaking at 1, and X·P·M = X·Wᵀ."""
    X, _ = series
    rng = np.random.default_rng(2)
    Wt = np.stack([rng.normal(0, 1, M_BASIS), 3.0 * rng.random(M_BASIS)])
    P, M, names = file_plan({"weights": Wt.tolist(), "names": ["f1", "f2"]}, basis)
    assert names == ["f1+", "f1-", "f2"]
    assert np.all((P >= 0) & (P <= 1)) and np.allclose(P.max(0), 1.0)
    assert np.allclose(X @ P @ M, X @ Wt.T, rtol=1e-10, atol=1e-10)


def test_series_features_without_a_capture_model_are_ideal(series, design, basis):
    X, _ = series
    est, info = design
    F, used = series_features(X, info, basis, seed=0)
    assert used is None
    assert np.allclose(F, est.transform(X), rtol=1e-10, atol=1e-10)


def test_image_features_of_rendered_design_captures(series, design):
    """Rendered captures (images G·p of each row, as ``render --patterns w.json`` names its
    channels) → the feature images of the design's transform, pixel for pixel."""
    X, _ = series
    est, info = design
    rows = [{"name": n, "kind": "single", "scale": 1.0, "parts": [n], "weights": w}
            for n, w in zip(info["names"], info["weights"])]
    rinfo = {"kind": "weights", "rows": rows, "combination": info["combination"]}
    images = (X @ est.patterns_).T.reshape(-1, H, W)
    # channel order need not be the rows' order: channels are found by name
    F, fnames = image_features(images[::-1], info["names"][::-1], rinfo)
    expected = est.transform(X).T.reshape(-1, H, W)
    assert F.shape == expected.shape
    assert np.allclose(F, expected, rtol=1e-10, atol=1e-10)
    assert fnames == [f"feature_{i + 1}" for i in range(expected.shape[0])]


def test_image_features_of_rendered_pairs(series):
    """A signed row rendered as its ± parts (each scaled to peak 1: on non-overlapping caps
    the scale is the part's largest weight) and a scaled single row → the scores X·Wᵀ."""
    X, _ = series
    rng = np.random.default_rng(3)
    w1, w2 = rng.normal(0, 1, M_BASIS), 2.0 * rng.random(M_BASIS)
    wp, wn = np.maximum(w1, 0), np.maximum(-w1, 0)
    sp, sn, s2 = wp.max(), wn.max(), w2.max()
    rows = [{"name": "f1", "kind": "pair", "scale_pos": sp, "scale_neg": sn,
             "parts": ["f1+", "f1-"], "weights": w1.tolist()},
            {"name": "f2", "kind": "single", "scale": s2, "parts": ["f2"],
             "weights": w2.tolist()}]
    images = np.stack([X @ (wp / sp), X @ (wn / sn), X @ (w2 / s2)]).reshape(3, H, W)
    F, fnames = image_features(images, ["f1+", "f1-", "f2"], {"kind": "weights", "rows": rows})
    assert fnames == ["f1", "f2"]
    assert np.allclose(F, (X @ np.stack([w1, w2]).T).T.reshape(2, H, W), rtol=1e-10,
                       atol=1e-10)


# ---------------------------------------------------------------------------------------
# 5. the capture model recorded, replayed, and the captures simulated with it
# ---------------------------------------------------------------------------------------
def test_capture_model_record_frames(series, modelled):
    """Each capture: exposure 60/2 t_FW, peak the brightest scored pixel under the pattern
    as the projector shows it (levels in closed form), frames ⌈peak·t/(0.95·R_ref)⌉ (and
    frames_needed's)."""
    X, _ = series
    est, info, record, r_ref = modelled
    peaks = (X @ _shown_closed_form(est.patterns_)).max(0)
    assert record["budget_t_fw"] == 60 and record["r_ref"] == pytest.approx(r_ref)
    assert [c["name"] for c in record["captures"]] == info["names"]
    for c, pk in zip(record["captures"], peaks):
        assert c["exposure_t_fw"] == pytest.approx(30.0)
        assert c["peak"] == pytest.approx(pk, rel=1e-6)
        assert c["frames"] == max(1, math.ceil(pk * 30 / (0.95 * r_ref)))
        assert c["frames"] == frames_needed(pk, 30, SENSOR, r_ref)
        assert c["frames"] > 1  # the case tests the split, not the one-frame floor
    assert record["sensor"] == {"full_well_e": 1e4, "read_noise_e": 8.0, "adc_bits": 12,
                                "source": "t"}
    assert record["projector"] == {"bits": 8, "gamma": 2.2, "source": "t"}


def test_replay_capture_model_as_recorded(modelled, basis):
    """Replayed without flags: each camera's exposure t/R_ref and frames as recorded (its
    brightest pixel stays below 95 % of the well per frame), the recorded sensor and
    projector, every value from the weights file."""
    est, info, record, r_ref = modelled
    names = file_plan(info, basis)[2]
    cameras, projector, used = replay_capture_model(info, names, {})
    assert sorted(cameras) == sorted(names)
    for c in record["captures"]:
        cam = cameras[c["name"]]
        assert cam.exposure == pytest.approx(30.0 / r_ref)
        assert cam.frames == c["frames"]
        assert (cam.full_well, cam.read_noise_e, cam.bit_depth) == (1e4, 8.0, 12)
        assert c["peak"] * cam.exposure / cam.frames <= 0.95 + 1e-12
    assert (projector.gamma, projector.bits) == (2.2, 8)
    assert set(used["sources"].values()) == {"weights file"}


def test_replay_capture_model_with_flags(modelled, basis):
    """--budget 120: each capture 60 t_FW (exposure doubled), frames recomputed from the
    recorded peak (⌈peak·60/(0.95·R_ref)⌉); --read-noise 2: only the read noise changes.
    The overridden key's source is "flag", the others' "weights file"."""
    est, info, record, r_ref = modelled
    names = info["names"]
    base, _, _ = replay_capture_model(info, names, {})
    cams, _, used = replay_capture_model(info, names, {"budget": 120, "read_noise": None})
    assert used["budget_t_fw"] == 120
    assert used["sources"]["budget_t_fw"] == "flag"
    assert {k for k, v in used["sources"].items() if v == "flag"} == {"budget_t_fw"}
    for c in record["captures"]:
        cam = cams[c["name"]]
        assert cam.exposure == pytest.approx(2 * base[c["name"]].exposure)
        assert cam.frames == max(1, math.ceil(c["peak"] * 60 / (0.95 * r_ref)))
        assert used["captures"][c["name"]]["frames"] == cam.frames
    cams, _, used = replay_capture_model(info, names, {"read_noise": 2.0})
    assert {k for k, v in used["sources"].items() if v == "flag"} == {"read_noise_e"}
    for n in names:
        assert cams[n].read_noise_e == 2.0
        assert (cams[n].exposure, cams[n].frames) == (base[n].exposure, base[n].frames)


def test_simulated_captures_have_the_modelled_noise(series, modelled, basis):
    """The captures of 30 000 pixels (X tiled ten times) under the replayed capture model:
    unbiased against the noiseless captures X·shown(P), and of the variance of the capture
    model in closed form, per pixel of radiance c: shot·c + n·(σ_r² + Δ²/12)·shot²
    (shot = R_ref/(FW·t), Δ = FW/4095 the ADC step, n the frames). The mean of the
    standardised squared errors is 1 with a standard error √(2/N) ≈ 0.8 %; tolerance 4 %
    (5 SE); the mean error within 5 SE (its SE from the predicted variances). A
    factor-of-2 error in the exposure fails by 100 %."""
    X, _ = series
    est, info, record, r_ref = modelled
    Xt = np.tile(X, (10, 1))
    P, M, names = file_plan(info, basis)
    cameras, projector, _ = replay_capture_model(info, names, {})
    C = simulate_captures(Xt, P, names, cameras, projector, seed=0)
    ideal = Xt @ _shown_closed_form(P)
    step = SENSOR.full_well / (2 ** 12 - 1)
    for j, c in enumerate(record["captures"]):
        shot = r_ref / (SENSOR.full_well * c["exposure_t_fw"])
        var = shot * ideal[:, j] + c["frames"] * (8.0 ** 2 + step ** 2 / 12) * shot ** 2
        err = C[:, j] - ideal[:, j]
        assert abs(err.mean()) < 5 * math.sqrt(var.sum()) / err.size
        assert np.mean(err ** 2 / var) == pytest.approx(1.0, rel=0.04)


def test_series_features_with_a_capture_model(series, modelled, basis):
    """The features of noisy captures: unbiased against the noiseless features of the
    shown patterns, X·shown(P)·combination, per feature within 5 SE (SE: the sample
    standard deviation of the errors / √n, n = 3000); deterministic for a seed, other for
    another; what was used is the replayed record."""
    X, _ = series
    est, info, record, r_ref = modelled
    F, used = series_features(X, info, basis, seed=0)
    ideal = X @ _shown_closed_form(est.patterns_) @ est.combination_
    err = F - ideal
    se = err.std(axis=0, ddof=1) / math.sqrt(err.shape[0])
    assert np.all(se > 0)
    assert np.all(np.abs(err.mean(axis=0)) < 5 * se)
    assert used["sources"]["budget_t_fw"] == "weights file"
    assert [used["captures"][c["name"]]["frames"] for c in record["captures"]] == \
        [c["frames"] for c in record["captures"]]
    again, _ = series_features(X, info, basis, seed=0)
    other, _ = series_features(X, info, basis, seed=1)
    assert np.array_equal(F, again) and not np.allclose(F, other)


def test_recorded_classifier_reproduces_its_training_accuracy(series, modelled, basis):
    """What ``inspect --series`` of the design's own series and seed reports (the recorded
    classifiers on the features of captures simulated with the same noise seed) is the
    accuracy recorded at design time; the classes are separable enough that it is well
    above chance."""
    X, y = series
    est, info, record, r_ref = modelled
    classes = ["a", "b", "c"]
    rec = recorded_classifier(X, y, info, basis, classes=classes, seed=4)
    full = {**info, "classes": classes, "classifier": rec}
    F, _ = series_features(X, full, basis, seed=4)
    r = classify(full, F, y, classes)
    for clf in ("kmeans", "linear"):
        assert r["accuracy"][clf] == rec["training"]["accuracy"][clf]
        assert r["accuracy"][clf]["value"] > 0.6
    assert rec["class_names"] == classes


# ---------------------------------------------------------------------------------------
# 6. bad input at the function level
# ---------------------------------------------------------------------------------------
def test_file_plan_refuses_a_combination_of_the_wrong_shape(design, basis):
    est, info = design
    bad = {**info, "combination": np.ones((3, 2)).tolist()}  # 3 rows for 2 captures
    with pytest.raises(InputError, match="combination"):
        file_plan(bad, basis)
    with pytest.raises(InputError, match="combination"):
        file_plan({**info, "combination": [1.0, 2.0]}, basis)  # not a matrix


def test_image_features_refuses_a_combination_of_the_wrong_shape():
    rows = [{"name": n, "kind": "single", "scale": 1.0, "parts": [n], "weights": [1.0]}
            for n in ("a", "b")]
    images = np.ones((2, 4, 4))
    with pytest.raises(InputError, match="combination"):
        image_features(images, ["a", "b"], {"kind": "weights", "rows": rows,
                                            "combination": np.ones((3, 1)).tolist()})
    with pytest.raises(InputError, match="missing"):
        image_features(images[:1], ["a"], {"kind": "weights", "rows": rows})
    with pytest.raises(InputError, match="not a rendered weights file"):
        image_features(images, ["a", "b"], {"kind": "basis"})


def test_check_classes_refuses_other_classes():
    info = {"classes": ["copper", "solder"], "classifier": {"labels": [0, 1]}}
    check_classes(info, ["copper", "solder"], np.array([0, 1]))  # the file's own: fine
    with pytest.raises(InputError, match="not those the weights were made for"):
        check_classes(info, ["copper", "glass"], np.array([0, 1]))
    with pytest.raises(InputError, match=r"labels \[2\]"):
        check_classes(info, ["copper", "solder"], np.array([0, 1, 2]))


def test_replay_refuses_captures_that_are_not_the_parts(modelled):
    est, info, record, r_ref = modelled
    with pytest.raises(InputError, match="captures"):
        replay_capture_model(info, ["design_1", "other"], {})
    with pytest.raises(InputError, match="capture_model"):
        replay_capture_model({**info, "capture_model": {"sensor": {}}}, info["names"], {})


def test_recorded_predict_refuses_the_wrong_number_of_features():
    F, y, _ = _blobs((0, 1), l=2)
    rec = record_classifiers(F, y)
    for clf in ("kmeans", "linear"):
        with pytest.raises(InputError, match="2 feature"):
            recorded_predict(rec, np.ones((5, 3)), clf)
    with pytest.raises(InputError, match="classifier"):
        recorded_predict(rec, F, "forest")


# ---------------------------------------------------------------------------------------
# the commands end to end on a hand-written basis series (nothing rendered)
# ---------------------------------------------------------------------------------------
def _write_basis_series(path, basis, *, side=24, seed=5):
    """A labelled basis series as ``render --patterns basis:N`` writes one: m channels,
    the label channel (three classes, a background border), the basis recorded."""
    from catadioptric.simulator.files.exr import write_series
    X, y = _labelled_series(n=side * side, m=basis.m, seed=seed)
    labels = y.reshape(side, side).astype(float)
    labels[0, :] = -2  # background: not scored
    write_series(path, X.T.reshape(basis.m, side, side).astype(np.float32),
                 [f"basis_{j:03d}" for j in range(basis.m)], labels=labels,
                 metadata={"patterns": {"kind": "basis", "basis": basis.to_dict()},
                           "classes": ["a", "b", "c"]})
    return labels


def _json(path):
    import json
    with open(path, encoding="utf-8") as f:
        return json.load(f)


@pytest.mark.parametrize("command", [
    ["design", "--captures", "2", "--no-evaluation"],
    ["fit", "--method", "fda"],
    ["fit", "--method", "fda", "--budget", "30"],
])
def test_inspect_series_reproduces_the_recorded_training_accuracy(tmp_path, basis, command):
    """``design`` / ``fit`` record a classifier fitted on their series' pixels captured once
    with the capture model (noise seed --seed); ``inspect --series`` of the same series and
    seed applies it without refitting: the same accuracy and recall, to every recorded
    digit (what the weights file says it reproduces). ``fit --method fda`` writes signed
    rows (± pairs)."""
    from clirun import run_cli
    series = str(tmp_path / "s.exr")
    labels = _write_basis_series(series, basis)
    w = str(tmp_path / "w.json")
    r = run_cli(*command[:1], "--series", series, *command[1:], "--seed", "2", "--out", w,
                "--quiet")
    assert r.returncode == 0, r.stderr
    rec = _json(w)
    training = rec["classifier"]["training"]
    assert training["pixels"] == int(np.sum(labels >= 0))
    assert ("capture_model" in rec) == (command[0] == "design" or "--budget" in command)
    r = run_cli("inspect", "--weights", w, "--series", series, "--seed", "2",
                "--out", str(tmp_path / "ins"), "--quiet")
    assert r.returncode == 0, r.stderr
    got = _json(tmp_path / "ins" / "inspect.json")
    assert got["accuracy"] == training["accuracy"]
    assert got["recall"] == training["recall"]
    assert set(got["recall"]["linear"]) == {"a", "b", "c"}


# ---------------------------------------------------------------------------------------
# 7. the review's cases: overlapping caps, old recorded scenes, another capture model
# ---------------------------------------------------------------------------------------
def test_a_designed_row_brighter_than_the_projector_where_caps_overlap_is_scaled():
    """Caps that overlap add up: a designed row whose radiance exceeds the projector's full
    output there is shown scaled down to it (max_radiance, evaluated by the basis), its
    coefficient that scale, so that coefficient × capture is still the row's image; a row
    within the range is shown as it is."""
    from catadioptric.pipeline.pattern_files import row_captures
    b = BasisPatterns.regular(DeviceGeometry(), m=12, delta_deg=40.0)
    assert b.overlapping
    bright, dim = np.full(12, 0.9), np.full(12, 0.2) * (np.arange(12) % 2)
    peak = b.max_radiance(bright)
    assert peak > 1.0
    (r1, r2) = row_captures(np.stack([bright, dim]), ["a", "b"], b, scale_rows=False)
    (_, w1, c1), = r1["parts"]
    assert c1 == pytest.approx(peak) and np.allclose(c1 * w1, bright)
    assert b.max_radiance(w1) == pytest.approx(1.0)
    (_, w2, c2), = r2["parts"]
    if b.max_radiance(dim) <= 1.0:
        assert c2 == 1.0 and np.array_equal(w2, dim)


def test_a_scene_recorded_with_the_old_read_noise_is_read_in_electrons():
    """A series written before read noise was in e⁻ records [camera] read_noise in units of
    signal 1: rebuilding its scene (design --check-optical, report) reads it as
    read_noise_e = read_noise × full_well, what it meant; a scene file's old key is still
    refused."""
    from catadioptric.pipeline.settings import SceneConfig, load_scene_config
    d = load_scene_config(None).to_dict()
    d["camera"] = {k: v for k, v in d["camera"].items() if k not in ("read_noise_e",
                                                                      "frames")}
    d["camera"]["read_noise"] = 0.0
    d["given"] = {"camera": {"full_well": 2000.0, "read_noise": 0.004}}
    cam = SceneConfig.from_dict(d).camera
    assert (cam.full_well, cam.read_noise_e) == (2000.0, pytest.approx(8.0))
    d["given"] = {}
    assert SceneConfig.from_dict(d).camera.read_noise_e == 0.0
    d["given"] = {"camera": {"read_noise": 0.004}}  # no full well: no unit to convert into
    with pytest.raises(InputError, match="not expressible in e⁻"):
        SceneConfig.from_dict(d)


def test_captures_of_another_budget_differ_from_the_weights_capture_model(modelled, basis):
    """Two weights files of the same patterns at other budgets (fit --budget 10 and 60 give
    the same FDA weights): a render replaying one is not the other's capture model, and
    inspect names what differs."""
    from catadioptric.design.inspect_cmd import differences
    est, info, record, r_ref = modelled
    names = file_plan(info, basis)[2]
    used = replay_capture_model(info, names, {})[2]
    assert differences(record, used) == []
    other = replay_capture_model(info, names, {"budget": 10.0})[2]
    diff = differences(record, other)
    assert "budget_t_fw" in diff and all(f"capture {n}" in diff for n in names)
    noisier = replay_capture_model(info, names, {"read_noise": 2.0})[2]
    assert differences(record, noisier) == ["read_noise_e"]


def test_replay_refuses_a_budget_of_too_many_frames_and_a_malformed_model(modelled, basis):
    """--budget that would split a capture into more than design's 10 000 frames, and a
    capture model without a key or with impossible values: one-line errors, not a hang or a
    traceback."""
    est, info, record, r_ref = modelled
    names = file_plan(info, basis)[2]
    with pytest.raises(InputError, match="at most 10000"):
        replay_capture_model(info, names, {"budget": 1e9})
    broken = {**info, "capture_model": {**record, "sensor": {"full_well_e": 1e4}}}
    with pytest.raises(InputError, match="lacks or mistypes"):
        replay_capture_model(broken, names, {})
    for bad in ({"r_ref": 0.0}, {"captures": [{**c, "frames": 2.7} for c in record["captures"]]}):
        with pytest.raises(InputError, match="impossible values"):
            replay_capture_model({**info, "capture_model": {**record, **bad}}, names, {})
