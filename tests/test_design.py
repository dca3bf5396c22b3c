"""Patterns designed at a photon budget (features.design, features.budget, ``catadioptric
design``) against independent oracles: scikit-learn's LDA and the closed-form Bayes
direction for two Gaussian classes of equal covariance, finite differences of the
criterion, the capture model's own predicted variance; bad input refused."""
import json
import math

import numpy as np
import pytest
from sklearn.discriminant_analysis import LinearDiscriminantAnalysis

from catadioptric.features.budget import budget_accuracy, plan, pm_plan
from catadioptric.features.design import (
    CaptureNoise,
    NoiseAwareFDA,
    PatternDesign,
    combination,
    design,
    objective,
    scatter,
)
from catadioptric.simulator.capture.budget import (
    Sensor,
    capture,
    frames_needed,
    predicted_variance,
)
from catadioptric.simulator.errors import InputError


def _angle_deg(a, b):
    c = abs(a @ b) / np.linalg.norm(a) / np.linalg.norm(b)
    return math.degrees(math.acos(min(1.0, c)))


def _two_gaussians(n=40_000, seed=0):
    rng = np.random.default_rng(seed)
    sigma = np.diag([1.0, 2.0, 0.5, 1.0, 3.0]) + 0.3
    mu = np.array([0.3, -0.5, 0.2, 0.4, -0.2])
    y = np.arange(n) % 2
    X = rng.standard_normal((n, 5)) @ np.linalg.cholesky(sigma).T + np.outer(y, mu)
    return X, y, sigma, mu


def test_noiseless_signed_design_is_the_bayes_direction():
    """Two Gaussian classes of equal covariance Σ, no capture noise, one ± pair: the design's
    feature p⁺ − p⁻ is Fisher's direction of the sample — scikit-learn's LDA, to 0.01° —
    and the Bayes-optimal Σ⁻¹(μ₁ − μ₀) within the sample's own error (the angle between
    the sample's and the population's direction: ≈ √(m/n)/separation rad, ≈ 2° at
    n = 40 000; bound 5°)."""
    X, y, sigma, mu = _two_gaussians()
    d = design(X, y, captures=2, noise=CaptureNoise(), signed=True, seed=1)
    w = (d["patterns"] @ d["combination"])[:, 0]
    assert np.all((d["patterns"] >= 0) & (d["patterns"] <= 1))
    lda = LinearDiscriminantAnalysis().fit(X, y).coef_[0]
    assert _angle_deg(w, lda) < 0.01
    assert _angle_deg(w, np.linalg.solve(sigma, mu)) < 5.0
    # every start reaches the same maximum (the criterion has one for a single direction)
    assert max(d["starts"]) - min(d["starts"]) < 1e-6 * max(d["starts"])


@pytest.mark.parametrize("signed, k, frames", [(False, 3, False), (True, 4, False),
                                              (False, 3, True), (True, 4, True)])
def test_gradient_agrees_with_finite_differences(signed, k, frames):
    """With ``frames`` each capture's frames grow with its brightest pixel (relaxed: no
    ceiling), so the read noise's term depends on P too; the rate puts every capture of
    these patterns beyond one frame (checked)."""
    rng = np.random.default_rng(2)
    n, m = 3000, 6
    y = rng.integers(0, 3, n)
    X = 0.3 * rng.random((n, m)) + np.eye(3)[y] @ rng.random((3, m))
    sw, sb, g = scatter(X, y, "balanced")
    M = combination(k, signed)
    P = rng.random((m, k))
    noise = CaptureNoise(shot=0.01, read=0.002, frames_per_radiance=2.0 if frames else 0.0)
    if frames:
        assert np.all((X @ P).max(axis=0) * noise.frames_per_radiance > 1)
    J, grad = objective(P, sw, sb, g, M, noise, X)
    h = 1e-6
    num = np.zeros_like(P)
    for i in range(m):
        for j in range(k):
            E = np.zeros_like(P)
            E[i, j] = h
            num[i, j] = (objective(P + E, sw, sb, g, M, noise, X)[0]
                         - objective(P - E, sw, sb, g, M, noise, X)[0]) / (2 * h)
    # central differences: error O(h²·J''') ≪ 1e-6 of the gradient's scale
    assert np.abs(num - grad).max() <= 1e-6 * np.abs(grad).max()
    assert J > 0


def test_more_captures_never_do_worse_without_noise():
    """Without capture noise a further capture can only add a feature, and the criterion
    (a sum of generalised eigenvalues) of a feature set is at least that of any subset, so
    the optimum cannot fall with k. (At a fixed budget *with* noise it can: each capture
    then gets less exposure — which is what the design is for.)"""
    rng = np.random.default_rng(3)
    n, m = 4000, 8
    y = rng.integers(0, 4, n)
    X = 0.5 * rng.random((n, m)) + np.eye(4)[y] @ rng.random((4, m))
    J = [design(X, y, captures=k, noise=CaptureNoise(), seed=0, restarts=2)["objective"]
         for k in (1, 2, 3)]
    assert J[0] <= J[1] * (1 + 1e-9) and J[1] <= J[2] * (1 + 1e-9), J


def test_capture_noise_is_the_capture_models():
    """CaptureNoise at a budget = budget.predicted_variance for a capture of radiance c
    (shot ∝ c, read per frame, the frames that the capture's own brightest pixel needs —
    budget.frames_needed), and both = the variance of simulated captures (4 standard
    errors of a variance estimate over 200 000 draws)."""
    sensor = Sensor(full_well=1e3, read_noise=8.0, adc_bits=12)
    r_ref, budget, k = 0.2, 8.0, 4
    nz = CaptureNoise.at_budget(sensor, budget=budget, captures=k, r_ref=r_ref)
    for peak in np.geomspace(1e-3, 3.0, 97):
        assert nz.frames(peak) == frames_needed(peak, budget / k, sensor, r_ref), peak
    c = np.array([0.02, 0.1, 0.18])  # 2 t_FW: its brightest pixel needs 2 frames, R_ref's 3
    assert (nz.frames(c.max()), nz.frames(r_ref)) == (2, 3)
    pv = predicted_variance(c, t=budget / k, sensor=sensor, r_ref=r_ref)
    np.testing.assert_allclose(nz.shot * c + nz.frames(c.max()) * nz.read, pv, rtol=1e-12)
    draws = capture(c, t=budget / k, sensor=sensor, r_ref=r_ref,
                    rng=np.random.default_rng(0), draws=200_000)
    v = draws.var(axis=0)
    assert np.all(np.abs(v - pv) <= 4 * pv * math.sqrt(2 / 200_000) + 1e-12), (v, pv)


def test_noise_aware_fda_is_fda_with_the_noise_as_ridge():
    """Without noise, NoiseAwareFDA is FDA without shrinkage (same directions); with it, the
    ridge is (a·Σḡ + 2b)/m, and more noise moves the loading toward the between-class
    direction of the means (S_B's own eigenvector) — the limit of a large ridge."""
    from catadioptric.features import FDA
    rng = np.random.default_rng(4)
    n, m = 5000, 6
    y = rng.integers(0, 2, n)
    X = 0.2 * rng.standard_normal((n, m)) + 0.1 * np.eye(2)[y] @ rng.random((2, m)) + 0.5
    quiet = NoiseAwareFDA(full_well=1e12, read_noise=0.0, adc_bits=0, budget=1.0).fit(X, y)
    fda = FDA(shrinkage=0.0).fit(X, y)
    assert _angle_deg(quiet.loadings_[:, 0], fda.loadings_[:, 0]) < 1e-3
    loud = NoiseAwareFDA(full_well=10.0, read_noise=50.0, adc_bits=0, budget=0.01).fit(X, y)
    nz = loud.noise_
    sw, sb, g = scatter(X, y)
    assert loud.ridge_ == pytest.approx((nz.shot * g.sum() + 2 * loud.frames_ * nz.read) / m,
                                        rel=1e-12)
    d = X[y == 1].mean(0) - X[y == 0].mean(0)
    assert _angle_deg(loud.loadings_[:, 0], d) < _angle_deg(quiet.loadings_[:, 0], d)
    assert _angle_deg(loud.loadings_[:, 0], d) < 1.0


def test_designs_are_shown_as_the_projector_levels_and_their_criterion_is_exact():
    """Through a 4-bit projector linearised for γ 2.2, every designed weight is one of its
    16 levels ((i/15)^2.2), the patterns pass unchanged through it again (what render
    shows is what was designed), and the reported J is the criterion of those patterns
    with the exact (ceiled) frames — recomputed here from the capture model's
    frames_needed of each capture's brightest pixel, an independent count."""
    from catadioptric.simulator.capture.camera import ProjectorModel
    X, y, _, _ = _two_gaussians(n=3000)
    X = X - X.min()
    proj = ProjectorModel(gamma=2.2, bits=4)
    sensor = Sensor(full_well=1e4, read_noise=8.0, adc_bits=12)
    d = PatternDesign(captures=2, signed=True, budget=60.0, projector=proj, restarts=1,
                      full_well=1e4, read_noise=8.0).fit(X, y)
    levels = (np.arange(16) / 15) ** 2.2
    assert np.abs(d.patterns_[..., None] - levels).min(axis=-1).max() < 1e-6
    np.testing.assert_allclose(proj.emitted(d.patterns_), d.patterns_, atol=1e-6)
    sw, sb, g = scatter(X, y)
    r_ref, t = d.r_ref_, 60.0 / 2
    peaks = (X @ d.patterns_).max(axis=0)
    n = [frames_needed(p, t, sensor, r_ref) for p in peaks]
    assert max(n) < frames_needed(r_ref, t, sensor, r_ref)  # fewer frames than R_ref's
    Q = d.patterns_ @ combination(2, True)
    nz = d.noise_
    D = np.diag(nz.shot * (g @ d.patterns_) + nz.read * np.array(n, float))
    M = combination(2, True)
    J = np.trace(np.linalg.solve(Q.T @ sw @ Q + M.T @ D @ M, Q.T @ sb @ Q))
    assert d.objective_ == pytest.approx(J, rel=1e-9)


def test_pm_plan_reproduces_the_loadings():
    rng = np.random.default_rng(5)
    W = rng.standard_normal((7, 3))
    W[:, 2] = np.abs(W[:, 2])  # a loading with no negative part: one dark capture
    P, M = pm_plan(W)
    X = rng.random((50, 7))
    np.testing.assert_allclose(X @ P @ M, X @ W, rtol=1e-12, atol=1e-12)
    assert P.max() <= 1 and P.min() >= 0 and not P[:, 5].any()


def test_design_beats_fda_where_the_capture_noise_decides():
    """A problem made for it: two classes differ in a dim basis image (a small difference,
    a smaller within-class spread) and in a bright one that carries more spread; at full
    well 10⁵ e⁻ and 8 e⁻ read noise the dim image's ± capture is noisy, and FDA (γ = 0.3)
    weighs it by its scatter alone. Measured (5-fold CV, 4 000 pixels): FDA 0.726, the
    noise-aware FDA 0.881, the signed design 0.991, the non-negative design 0.998 — the
    design must beat FDA by 0.1 (≫ the CV's binomial SE √(a(1−a)/n) ≈ 0.007) and the
    noise-aware FDA must not lose to FDA."""
    rng = np.random.default_rng(6)
    n, m = 4000, 6
    y = np.arange(n) % 2
    X = 0.3 + 0.02 * rng.standard_normal((n, m))
    X[:, 0] = 0.01 + 0.004 * y + 0.0005 * rng.standard_normal(n)
    X[:, 1] += 0.02 * y
    sensor = Sensor(full_well=1e5, read_noise=8.0, adc_bits=12)
    kw = dict(captures=2, sensor=sensor, budget=1.0, r_ref=float(X.sum(1).max()),
              n_splits=5, seed=0)
    acc = {meth: budget_accuracy(X, y, X.sum(1), meth, **kw)["kmeans"]
           for meth in ("fda", "fda_noise", "design_signed")}
    assert acc["design_signed"] > acc["fda"] + 0.1 and acc["design_signed"] > 0.95, acc
    assert acc["fda_noise"] >= acc["fda"], acc


def test_designs_are_deterministic_and_bad_input_is_refused():
    X, y, _, _ = _two_gaussians(n=2000)
    X = X - X.min()  # radiances are non-negative
    a = PatternDesign(captures=2, seed=3).fit(X, y)
    b = PatternDesign(captures=2, seed=3).fit(X, y)
    np.testing.assert_array_equal(a.patterns_, b.patterns_)
    assert a.transform(X).shape == (2000, 1)  # two classes: one discriminant coordinate
    with pytest.raises(InputError, match="captures"):
        PatternDesign(captures=0).fit(X, y)
    with pytest.raises(InputError, match="at most"):
        PatternDesign(captures=6).fit(X, y)
    with pytest.raises(InputError, match="even"):
        PatternDesign(captures=3, signed=True).fit(X, y)
    with pytest.raises(InputError, match="class_weight"):
        PatternDesign(class_weight="by-mood").fit(X, y)
    with pytest.raises(InputError, match="two classes"):
        PatternDesign().fit(X, np.zeros(len(y), int))
    with pytest.raises(InputError, match="budget"):
        PatternDesign(budget=float("nan")).fit(X, y)
    with pytest.raises(InputError, match="full_well"):
        PatternDesign(full_well=0).fit(X, y)
    with pytest.raises(InputError, match="unknown method"):
        plan("astrology", X, y, captures=2, sensor=Sensor(), budget=1.0, r_ref=1.0)
    assert json.dumps(a.get_params())  # plain parameters (scikit-learn's clone)


def test_design_command_writes_weights_that_render_takes(tmp_path):
    """``catadioptric design`` on a labelled basis series: a weights file with the camera
    model it was designed for, its evaluation beside FDA at the same captures and budget,
    and patterns that ``render --patterns`` takes (each ± row split into its parts)."""
    from clirun import run_cli
    from test_scenes import _two_plates
    toml = _two_plates(tmp_path, res=16)
    series = tmp_path / "s.exr"
    common = ["--scene", str(toml), "--res", "16", "--delta", "25", "--rung", "distant",
              "--quiet"]
    r = run_cli("render", "--patterns", "basis:12", "--spp", "16", "--seed", "1",
                "--out", series, *common)
    assert r.returncode == 0, r.stderr
    w = tmp_path / "w.json"
    r = run_cli("design", "--series", series, "--captures", "2", "--signed", "--folds", "3",
                "--full-well", "1e4", "--read-noise", "8", "--out", w)
    assert r.returncode == 0, r.stderr
    assert "design_signed" in r.stderr and "fda_noise" in r.stderr
    d = json.loads(w.read_text())
    assert d["names"] == ["design_1", "design_2"] and d["signed"] and d["captures"] == 2
    sensor = d["capture_model"]["sensor"]
    assert sensor["full_well_e"] == 1e4 and sensor["read_noise_e"] == 8
    P = np.array(d["weights"])  # one row per capture: what the projector shows
    assert P.shape == (2, 12) and P.min() >= 0 and P.max() <= 1
    # no scene: the budget studies' projector, 8 bits linearised for γ 2.2; the weights are
    # its levels, and each capture's frames are recorded
    assert (d["capture_model"]["projector"]["bits"],
            d["capture_model"]["projector"]["gamma"]) == (8, 2.2)
    levels = (np.arange(256) / 255) ** 2.2
    assert np.abs(P[..., None] - levels).min(axis=-1).max() < 1e-6
    assert [c["name"] for c in d["capture_model"]["captures"]] == d["names"]
    assert all(c["exposure_t_fw"] == 30.0 and c["frames"] >= 1
               for c in d["capture_model"]["captures"])
    C = np.array(d["combination"])  # a ± pair: the feature is c₁ − c₂, rescaled
    assert C.shape == (2, 1) and C[0, 0] == pytest.approx(-C[1, 0])
    ev = d["evaluation"]["methods"]
    assert set(ev) == {"design_signed", "fda", "fda_noise"}
    # two paints that differ in colour: separable by a designed pair as by FDA's
    assert ev["design_signed"]["kmeans"] > 0.9, ev
    out = tmp_path / "r.exr"
    r = run_cli("render", "--patterns", w, "--spp", "4", "--out", out, *common)
    assert r.returncode == 0, r.stderr
    from catadioptric.simulator.files.exr import read_series
    images, names, _, meta = read_series(out)
    assert names == ["design_1", "design_2"]  # each row one capture (non-negative)
    # the camera from a scene file's [camera] (read noise in e⁻ there too)
    cam_toml = tmp_path / "cam.toml"
    cam_toml.write_text(toml.read_text().replace(
        "[camera]", "[camera]\nfull_well = 2000.0\nread_noise_e = 8.0\nbit_depth = 10"))
    w3 = tmp_path / "w3.json"
    r = run_cli("design", "--series", series, "--captures", "2", "--scene", cam_toml,
                "--no-evaluation", "--out", w3, "--quiet")
    assert r.returncode == 0, r.stderr
    d3 = json.loads(w3.read_text())
    cam = d3["capture_model"]["sensor"]
    assert (cam["full_well_e"], cam["adc_bits"]) == (2000.0, 10) and "cam.toml" in cam["source"]
    # the scene's [projector] (ideal: bits 0) unless the flags say otherwise
    proj = d3["capture_model"]["projector"]
    assert proj["bits"] == 0 and "cam.toml" in proj["source"]
    w4 = tmp_path / "w4.json"
    r = run_cli("design", "--series", series, "--captures", "2", "--scene", cam_toml,
                "--projector-bits", "3", "--no-evaluation", "--out", w4, "--quiet")
    assert r.returncode == 0, r.stderr
    d4 = json.loads(w4.read_text())
    proj = d4["capture_model"]["projector"]
    assert proj["bits"] == 3 and proj["source"].startswith("the flags")
    P4 = np.array(d4["weights"])
    assert np.unique(np.round(P4, 6)).size <= 8  # at most the 3-bit projector's 8 levels
    assert cam["read_noise_e"] == pytest.approx(8.0)
    # the same seed, the same file
    w2 = tmp_path / "w2.json"
    r = run_cli("design", "--series", series, "--captures", "2", "--signed", "--folds", "3",
                "--full-well", "1e4", "--read-noise", "8", "--out", w2, "--quiet")
    assert r.returncode == 0 and json.loads(w2.read_text())["weights"] == d["weights"]


def test_a_dark_capture_a_small_class_and_non_finite_values_are_refused():
    """Classes that differ in brightness only: the ± design leaves its − capture dark (the
    criterion gains nothing from it), which no projector can show — the command says so in
    one line. A class with fewer pixels than folds, and non-finite values, are refused."""
    from catadioptric.design.design_cmd import check_no_dark
    rng = np.random.default_rng(0)
    n = 2000
    y = np.arange(n) % 2
    X = (np.outer(0.2 + 0.05 * y + 0.01 * rng.standard_normal(n), np.ones(6))
         + 0.001 * rng.standard_normal((n, 6)))
    d = PatternDesign(captures=2, signed=True, budget=1.0).fit(X, y)
    assert d.patterns_.max(axis=0).min() == 0  # one capture dark
    with pytest.raises(InputError, match=r"capture\(s\) \[2\] of 2 dark"):
        check_no_dark(d)
    y_small = y.copy()
    y_small[:-3] = 0  # the second class: 3 pixels
    y_small[-3:] = 1
    with pytest.raises(InputError, match="at least 10 pixels in every class"):
        budget_accuracy(X, y_small, X.sum(1), "uniform", captures=2, sensor=Sensor(),
                        budget=1.0, r_ref=1.0)
    Xn = X.copy()
    Xn[5, 2] = np.nan
    with pytest.raises(InputError, match="non-finite"):
        design(Xn, y, captures=2, noise=CaptureNoise())
