"""Designs across instances and for the rarest class (features.design: ``groups``,
``instances``, ``objective``; features.budget.holdout_accuracy; ``design --series A B
--holdout C``) against independent oracles: the closed-form Fisher direction of a stated
scatter, the law of total covariance, scikit-learn's own classifiers on the same features,
and the per-instance criteria the mean design reaches."""
import json
import math

import numpy as np
import pytest

from catadioptric.features.budget import holdout_accuracy
from catadioptric.features.design import (
    CaptureNoise,
    aggregate_objective,
    criterion_terms,
    combination,
    design,
    instance_scatter,
    scatter,
)
from catadioptric.simulator.capture.budget import Sensor
from catadioptric.simulator.errors import InputError
from test_design import _angle_deg


def central_differences(f, P, h=1e-6):
    """∂f/∂P by central differences (error O(h²) times f's third derivative): the oracle of
    the analytic gradients."""
    num = np.zeros_like(P)
    for idx in np.ndindex(P.shape):
        E = np.zeros_like(P)
        E[idx] = h
        num[idx] = (f(P + E) - f(P - E)) / (2 * h)
    return num


def _instances(shifts, n=3000, m=6, seed=0):
    """Two Gaussian classes (covariance 0.01·I, means 1 and 1 + (0.5, 0.3, 0, …)), one
    instance per shift: class 1's mean moved by shift·w₁ in that instance, w₁ the one-
    instance optimum (the mean difference, the covariance being isotropic)."""
    rng = np.random.default_rng(seed)
    dmu = np.zeros(m)
    dmu[:2] = (0.5, 0.3)
    w1 = dmu / np.linalg.norm(dmu)
    X, y, g = [], [], []
    for i, a in enumerate(shifts):
        for c in (0, 1):
            mu = 1.0 + c * (dmu + a * w1 + 0.05 * a * np.eye(m)[2])
            X.append(mu + 0.1 * rng.standard_normal((n, m)))
            y += [c] * n
            g += [i] * n
    return np.vstack(X), np.array(y), np.array(g), w1


def test_instance_scatter_is_the_pooled_scatter_split():
    """S_W,inst + S_I = the pooled within-class scatter (the law of total covariance), for
    both class weightings; S_I is the class means' sampling scatter alone when the
    instances are the same draw (entries ≈ σ²/n = 0.01/3000 ≈ 3·10⁻⁶; bound 20×)."""
    X, y, g, _ = _instances((-1.0, 0.0, 1.0))
    for cw in ("size", "balanced"):
        sw_i, s_i = instance_scatter(X, y, g, cw)
        assert np.allclose(sw_i + s_i, scatter(X, y, cw)[0], atol=1e-12)
    X0, y0, g0, _ = _instances((0.0, 0.0))
    assert np.abs(instance_scatter(X0, y0, g0)[1]).max() < 20 * 0.01 / 3000


def test_the_multi_instance_design_turns_away_from_the_shift():
    """The instances move class 1 along the one-instance optimum w₁. Without capture noise
    and with one ± pair, the design with the shift counted λ times is Fisher's direction of
    S_W,inst + λ·S_I, the closed form (to 0.05°), and lies further from w₁ than the design
    on one instance, which is w₁'s own direction (within 2°)."""
    X, y, g, w1 = _instances((-1.0, 0.0, 1.0))
    one = design(X[g == 1], y[g == 1], captures=2, signed=True, noise=CaptureNoise())
    w_one = (one["patterns"] @ one["combination"])[:, 0]
    assert _angle_deg(w_one, w1) < 2.0
    sw_i, s_i = instance_scatter(X, y, g)
    mu = np.array([X[y == c].mean(0) for c in (0, 1)])
    for lam in (1.0, 10.0):
        d = design(X, y, captures=2, signed=True, noise=CaptureNoise(), groups=g,
                   instances="nuisance", instance_weight=lam)
        w = (d["patterns"] @ d["combination"])[:, 0]
        closed = np.linalg.solve(sw_i + lam * s_i, mu[1] - mu[0])
        assert _angle_deg(w, closed) < 0.05
    assert _angle_deg(w, w1) > _angle_deg(w_one, w1) + 10.0


def test_the_worst_case_is_never_below_the_means_worst_instance():
    """Over instances whose best directions differ, the worst-case design's smallest
    per-instance criterion is at least that of the mean design (which it starts from), and
    its exact objective is that smallest criterion."""
    X, y, g, _ = _instances((-2.0, 0.0, 0.5, 3.0), n=1500)
    noise = CaptureNoise(shot=0.002, read=1e-5)
    kw = dict(captures=2, signed=False, noise=noise, groups=g, restarts=2, seed=3)
    mean = design(X, y, instances="mean", **kw)
    worst = design(X, y, instances="worst", **kw)
    assert min(worst["per_instance"]) >= min(mean["per_instance"]) * (1 - 1e-9)
    assert worst["objective"] == pytest.approx(min(worst["per_instance"]), rel=1e-9)
    assert mean["objective"] == pytest.approx(np.mean(mean["per_instance"]), rel=1e-9)


def test_the_soft_minimums_gradient_agrees_with_finite_differences():
    rng = np.random.default_rng(5)
    n, m, k = 1200, 5, 2
    y = rng.integers(0, 3, n)
    g = rng.integers(0, 2, n)
    X = 0.3 * rng.random((n, m)) + np.eye(3)[y] @ rng.random((3, m)) + 0.2 * g[:, None]
    terms, how = criterion_terms(X, y, g, instances="worst", objective="worst_pair")
    assert how == ("min", "min") and len(terms) == 2 and len(terms[0]) == 3
    M = combination(k, False)
    noise = CaptureNoise(shot=0.01, read=0.002)
    P = rng.random((m, k))
    J, grad = aggregate_objective(P, terms, how, M, noise)
    num = central_differences(lambda Q: aggregate_objective(Q, terms, how, M, noise)[0], P)
    assert np.abs(num - grad).max() <= 1e-5 * np.abs(grad).max()
    # the soft minimum lies between the exact minimum and the mean of the terms
    exact = aggregate_objective(P, terms, how, M, noise, soft=False)[0]
    assert exact <= J <= aggregate_objective(P, terms, ("mean", "mean"), M, noise)[0]


def _rare_defect(n=20_000, seed=0):
    """A good part (93 %), a scratch (5 %) and a dent (2 %) in 4 basis images: the dent
    differs from the good part by 0.4 along a direction of large within-class variance
    (σ 0.14), the scratch by 0.12 along a quiet one (σ 0.045)."""
    rng = np.random.default_rng(seed)
    y = rng.choice(3, n, p=(0.93, 0.05, 0.02))
    cov = np.diag([0.02, 0.002, 0.02, 0.002])
    means = np.array([[1.0, 1.0, 1.0, 1.0], [1.0, 1.12, 1.0, 1.0], [1.4, 1.0, 1.0, 1.0]])
    X = means[y] + rng.standard_normal((n, 4)) @ np.sqrt(cov)
    return X, y


def test_the_worst_pair_protects_the_worst_class():
    """One ± pair (one feature) for three classes: the size-weighted Fisher design gives
    the worst-separated pair up for the others; the worst-pair design's smallest pairwise
    ratio is larger (its own optimum), and on fresh pixels of the same parts the worst
    class's recall under the class-balanced linear classifier rises by more than 0.1
    (measured: 0.42 → 0.66; the rare dent's 0.51 → 0.86)."""
    X, y = _rare_defect()
    Xt, yt = _rare_defect(seed=1)
    noise = CaptureNoise(shot=1e-4, read=1e-7)
    kw = dict(captures=2, signed=True, noise=noise, restarts=2, seed=0)
    fisher = design(X, y, **kw)
    pair = design(X, y, objective="worst_pair", **kw)
    terms, how = criterion_terms(X, y, objective="worst_pair")
    M = combination(2, True)

    def worst_pair(d):
        return aggregate_objective(d["patterns"], terms, how, M, noise, soft=False)[0]
    assert worst_pair(pair) >= worst_pair(fisher)
    from catadioptric.features.evaluation import _linear_classifier

    def recalls(d):
        W = d["patterns"] @ d["combination"]
        pred = _linear_classifier(0, "balanced").fit(X @ W, y).predict(Xt @ W)
        return np.array([np.mean(pred[yt == c] == c) for c in range(3)])
    assert recalls(pair).min() > recalls(fisher).min() + 0.1
    assert recalls(pair)[2] > recalls(fisher)[2]


def test_holdout_is_judged_on_the_held_out_rows_by_the_fitted_classifiers():
    """holdout_accuracy's linear accuracy equals scikit-learn's logistic regression fitted on
    the same noisy training features and applied to the held-out ones (the same noise
    draws: the oracle recomputes them from the plan), and its SE is binomial."""
    X, y, g, _ = _instances((0.0, 0.5), n=800)
    Xh, yh, _, _ = _instances((0.25,), n=500, seed=7)
    sensor = Sensor(full_well=1e4, read_noise=8.0, adc_bits=12)
    kw = dict(captures=2, sensor=sensor, budget=60.0, r_ref=float(np.percentile(X.sum(1), 99)),
              seed=2)
    r = holdout_accuracy(X, y, X.sum(1), (Xh, yh, Xh.sum(1)), "design", groups=g,
                         design_options={"instances": "nuisance"}, **kw)
    a = r["linear"]["accuracy"]
    assert r["linear"]["se"] == pytest.approx(math.sqrt(a * (1 - a) / yh.size))
    from catadioptric.features.budget import captured_features
    from catadioptric.features.evaluation import _linear_classifier
    rng = np.random.default_rng(2)
    ck = dict(sensor=sensor, budget=60.0, r_ref=kw["r_ref"], rng=rng)
    F = captured_features(X, X.sum(1), r["patterns"], r["combination"], **ck)
    Fh = captured_features(Xh, Xh.sum(1), r["patterns"], r["combination"], **ck)
    pred = _linear_classifier(2).fit(F, y).predict(Fh)
    assert a == pytest.approx(float(np.mean(pred == yh)), abs=1e-12)
    assert a > 0.9
    with pytest.raises(InputError, match="held-out rows have 3 basis images"):
        holdout_accuracy(X, y, X.sum(1), (Xh[:, :3], yh, Xh.sum(1)), "fda", **kw)


def test_bad_instances_are_refused():
    X, y, g, _ = _instances((0.0, 1.0), n=200)
    with pytest.raises(InputError, match="at least two instances"):
        design(X, y, captures=2, noise=CaptureNoise(), groups=np.zeros(y.size))
    g2 = g.copy()
    g2[(g == 1) & (y == 1)] = 0  # instance 1 without class 1
    with pytest.raises(InputError, match="no pixels of class"):
        design(X, y, captures=2, noise=CaptureNoise(), groups=g2)
    with pytest.raises(InputError, match="instances must be one of"):
        criterion_terms(X, y, g, instances="median")
    with pytest.raises(InputError, match="objective must be one of"):
        criterion_terms(X, y, g, objective="recall")


def test_design_command_across_instances_with_a_holdout(tmp_path):
    """``design --series A B --holdout C --relative-error``: the weights file records the
    relative error and the instances it was
    designed on and tested on (path, SHA-256, pixels), each instance's criterion, and the
    held-out accuracy of the design beside FDA, the noise-aware FDA and uniform light, both
    classifiers; a held-out series of another basis is refused in one line naming it."""
    import hashlib

    from clirun import run_cli
    from test_scenes import _two_plates
    toml = _two_plates(tmp_path, res=16)
    common = ["--scene", str(toml), "--res", "16", "--delta", "25", "--rung", "distant",
              "--quiet"]
    paths = []
    for seed in (1, 2, 3):
        p = tmp_path / f"s{seed}.exr"
        r = run_cli("render", "--patterns", "basis:12", "--spp", "16", "--seed", str(seed),
                    "--out", p, *common)
        assert r.returncode == 0, r.stderr
        paths.append(p)
    w = tmp_path / "w.json"
    r = run_cli("design", "--series", paths[0], paths[1], "--holdout", paths[2],
                "--captures", "2", "--signed", "--folds", "3", "--instances", "worst",
                "--relative-error", "0.02", "--recall-floor", "right=0.97", "--out", w)
    assert r.returncode == 0, r.stderr
    assert "held-out instances" in r.stderr
    d = json.loads(w.read_text())
    inst = d["instances"]
    assert [i["sha256"] for i in inst["design"]] == [
        hashlib.sha256(p.read_bytes()).hexdigest() for p in paths[:2]]
    assert inst["holdout"][0]["path"] == str(paths[2]) and inst["criterion"] == "worst"
    assert d["relative_error"] == 0.02
    assert len(inst["per_instance_objective"]) == 2
    assert d["objective"] == pytest.approx(min(inst["per_instance_objective"]), rel=1e-9)
    ho = d["holdout"]["methods"]
    assert set(ho) == {"design_signed", "fda", "fda_noise", "uniform"}
    for meth, res in ho.items():
        for clf in ("kmeans", "linear"):
            assert 0 <= res[clf]["accuracy"] <= 1 and res[clf]["se"] >= 0
            assert set(res[clf]["recall"]) == set(d["classes"]), (meth, res)
    assert ho["design_signed"]["kmeans"]["accuracy"] > 0.9
    floor = d["classifier"]["linear"]["recall_floor"]
    assert floor["floor"] == 0.97 and floor["label"] == d["classes"].index("right")
    assert set(ho["design_signed"]["linear_floor"]["recall"]) == set(d["classes"])
    r = run_cli("design", "--series", paths[0], "--captures", "2", "--recall-floor",
                "dent=0.9", "--out", tmp_path / "bad.json")
    assert r.returncode != 0 and "no class 'dent'" in r.stderr
    other = tmp_path / "other.exr"
    r = run_cli("render", "--patterns", "basis:8", "--spp", "4", "--out", other, *common)
    assert r.returncode == 0, r.stderr
    bad = tmp_path / "bad.json"
    r = run_cli("design", "--series", paths[0], "--holdout", other, "--captures", "2",
                "--out", bad)
    assert r.returncode != 0 and "another basis" in r.stderr and str(other) in r.stderr
    assert not bad.exists()


def test_the_relative_error_is_the_mean_square_of_the_captures_and_its_gradient_agrees():
    """capture_variance's relative term is relative²·mean((X p_j)²) over the rows (size
    weights: the plain mean; the oracle computes it from the rows), and the criterion's
    gradient with it agrees with central differences."""
    from catadioptric.features.design import capture_variance, objective, second_moment
    rng = np.random.default_rng(4)
    n, m, k = 2000, 5, 3
    y = rng.integers(0, 3, n)
    X = 0.3 * rng.random((n, m)) + np.eye(3)[y] @ rng.random((3, m))
    sw, sb, g = scatter(X, y)
    R = second_moment(sw, sb, g)
    P = rng.random((m, k))
    noise = CaptureNoise(relative=0.07)
    d, _, _ = capture_variance(P, g, noise, moment=R)
    assert np.allclose(d, 0.07 ** 2 * np.mean((X @ P) ** 2, axis=0), rtol=1e-10)
    with pytest.raises(InputError, match="second moment"):
        capture_variance(P, g, noise)
    noise = CaptureNoise(shot=0.01, read=0.002, relative=0.05)
    M = combination(k, False)
    J, grad = objective(P, sw, sb, g, M, noise, X, moment=R)
    num = central_differences(lambda Q: objective(Q, sw, sb, g, M, noise, X, moment=R)[0], P)
    assert np.abs(num - grad).max() <= 1e-6 * np.abs(grad).max()


def test_a_design_for_a_relative_error_leaves_the_small_difference_of_bright_captures():
    """Two bright images that differ by 1 % between the classes (their common brightness
    varies and cancels in their difference: d' ≈ 7 without error) and a dim one that
    differs by 2σ. Designed without a relative error, the ± pair is the bright difference;
    designed for a 5 % relative error, it turns to the dim image, and with that error drawn
    on fresh pixels it is the better one by more than 0.2 in accuracy (LDA, an oracle
    outside the design)."""
    from sklearn.discriminant_analysis import LinearDiscriminantAnalysis

    def parts(n, seed):
        rng = np.random.default_rng(seed)
        y = np.arange(n) % 2
        s = 1.0 + 0.1 * rng.standard_normal(n)
        X = np.stack([s + 0.01 * y + 0.001 * rng.standard_normal(n),
                      s + 0.001 * rng.standard_normal(n),
                      0.1 + 0.02 * y + 0.01 * rng.standard_normal(n)], 1)
        return X, y
    X, y = parts(4000, 0)
    Xt, yt = parts(4000, 1)
    plain = design(X, y, captures=2, signed=True, noise=CaptureNoise(), restarts=2)
    robust = design(X, y, captures=2, signed=True, noise=CaptureNoise(relative=0.05),
                    restarts=2)
    w_plain = (plain["patterns"] @ plain["combination"])[:, 0]
    w_robust = (robust["patterns"] @ robust["combination"])[:, 0]
    assert abs(w_plain[2]) < 0.1 * np.abs(w_plain[:2]).max()
    assert abs(w_robust[2]) > 0.9 * np.abs(w_robust).max()
    rng = np.random.default_rng(9)

    def accuracy(d):
        def feats(A):
            C = A @ d["patterns"]
            return (C * (1 + 0.05 * rng.standard_normal(C.shape))) @ d["combination"]
        lda = LinearDiscriminantAnalysis().fit(feats(X), y)
        return float(np.mean(lda.predict(feats(Xt)) == yt))
    assert accuracy(robust) > accuracy(plain) + 0.2


def test_the_balanced_logistic_pairs_decide_as_the_classifier_of_all_basis_images():
    """objective balanced_logistic: c − 1 ± pairs whose features, without noise, let a
    class-balanced linear classifier decide as the same classifier on all m basis images
    (scikit-learn's, fitted on the rows themselves): the same label on ≥ 99 % of fresh
    pixels. (On these equal-covariance Gaussian classes Fisher's two discriminants span
    the same plane, so no advantage is asserted here; on the scratched part it is
    measured: benchmarks/design_instances.py.)"""
    from catadioptric.features.design import PatternDesign
    from catadioptric.features.evaluation import _linear_classifier
    X, y = _rare_defect()
    Xt, yt = _rare_defect(seed=1)
    kw = dict(captures=4, signed=True, full_well=1e9, read_noise=0.0, adc_bits=0,
              budget=1e3, restarts=1)
    est = PatternDesign(objective="balanced_logistic", **kw).fit(X, y)
    assert est.patterns_.shape == (4, 4) and est.combination_.shape == (4, 2)
    F, Ft = X @ est.loadings_, Xt @ est.loadings_
    ours = _linear_classifier(0, "balanced").fit(F, y).predict(Ft)
    oracle = _linear_classifier(0, "balanced").fit(X, y).predict(Xt)
    assert np.mean(ours == oracle) >= 0.99
    assert est.patterns_.min() >= 0 and est.patterns_.max() <= 1
    with pytest.raises(InputError, match="± pairs"):
        PatternDesign(objective="balanced_logistic", captures=2).fit(X, y)


def test_design_renders_a_scenes_instances_once_and_judges_on_held_out_ones(tmp_path):
    """``design --scene S --train-instances 2 --holdout-instances 1``: the instances (the
    scene's object with its variation seeds moved on) are rendered as basis series into the
    cache, named by the hash of what changes their pixels; they differ from one another
    (another part, not another noise draw); the design records them and its held-out
    accuracy; a second run renders nothing (the same files, untouched) and writes the same
    weights; the flags that go with --train-instances are refused without it."""
    from clirun import run_cli
    from test_scenes import _two_plates

    from catadioptric.simulator.files.exr import read_series
    toml = _two_plates(tmp_path, res=16)
    w = tmp_path / "w.json"
    args = ["design", "--scene", toml, "--train-instances", "2", "--holdout-instances", "1",
            "--res", "16", "--captures", "2", "--signed", "--folds", "3",
            "--check-optical", "off", "--no-evaluation", "--out", w]
    r = run_cli(*args)
    assert r.returncode == 0, r.stderr
    cache = tmp_path / "w.instances"
    files = sorted(cache.glob("instance_*.exr"), key=lambda f: int(f.name.split("_")[1]))
    assert [f.name.split("_")[1] for f in files] == ["0", "1", "100"]
    imgs = {f.name.split("_")[1]: read_series(f) for f in files}
    assert imgs["0"][3]["instance"] == 0 and imgs["100"][3]["instance"] == 100
    assert not np.allclose(imgs["0"][0], imgs["1"][0])
    d = json.loads(w.read_text())
    assert [i["path"] for i in d["instances"]["design"]] == [str(f) for f in files[:2]]
    assert d["instances"]["holdout"][0]["path"] == str(files[2])
    assert d["holdout"]["methods"]["design_signed"]["kmeans"]["accuracy"] > 0.9
    stamps = [f.stat().st_mtime_ns for f in files]
    w2 = tmp_path / "w2.json"
    r = run_cli(*args[:-1], w2, "--instances-cache", cache)
    assert r.returncode == 0, r.stderr
    assert "(cached)" in r.stderr and "rendering the basis series" not in r.stderr
    assert [f.stat().st_mtime_ns for f in files] == stamps
    assert json.loads(w2.read_text())["weights"] == d["weights"]
    r = run_cli("design", "--series", files[0], "--holdout-instances", "2", "--captures",
                "2", "--out", tmp_path / "bad.json")
    assert r.returncode != 0 and "go with --train-instances" in r.stderr


def test_another_part_is_placed_anew_where_its_variation_says_so(tmp_path):
    """A mesh object with pose_jitter_deg / pose_jitter_mm: another(k) moves it rigidly
    (every pairwise distance kept, z unchanged) by a rotation about the optical axis and a
    shift across it, the same for the same k and other for another k; its brushing
    direction turns by the rotation measured from the vertices (Procrustes, an oracle
    outside the draw); k = 0, and an object without the keys, stay where they are."""
    from catadioptric.scenes.objects import MeshObjects, normalise
    from test_scenes import _plate
    _plate(tmp_path / "a.ply", -8, -8, 0, 8)
    _plate(tmp_path / "b.ply", 0, -8, 8, 8)
    spec = normalise([
        {"mesh": "a.ply", "label": "left", "material": "aluminium_brushed",
         "variation": {"seed": 3, "pose_jitter_deg": 5.0, "pose_jitter_mm": 0.5}},
        {"mesh": "b.ply", "label": "right", "variation": {"seed": 4}}], base=str(tmp_path))
    part = MeshObjects(spec)
    v0 = [np.asarray(m.vertices) for m in part.meshes]
    assert all(np.array_equal(a, np.asarray(m.vertices))
               for a, m in zip(v0, part.another(0).meshes))
    one, again, two = part.another(1), part.another(1), part.another(2)
    v1 = np.asarray(one.meshes[0].vertices)
    assert np.array_equal(v1, np.asarray(again.meshes[0].vertices))
    assert not np.allclose(v1, np.asarray(two.meshes[0].vertices))
    assert np.array_equal(v0[1], np.asarray(one.meshes[1].vertices))  # no jitter keys

    def dists(v):
        return np.linalg.norm(v[:, None] - v[None], axis=-1)
    assert np.allclose(dists(v1), dists(v0[0]), atol=1e-9)
    assert np.allclose(v1[:, 2], v0[0][:, 2], atol=1e-12)
    a, b = v0[0][:, :2] - v0[0][:, :2].mean(0), v1[:, :2] - v1[:, :2].mean(0)
    u, _, vt = np.linalg.svd(a.T @ b)
    r = (u @ vt).T
    turn = math.degrees(math.atan2(r[1, 0], r[0, 0]))
    assert 0 < abs(turn) < 30 and np.linalg.norm(v1.mean(0) - v0[0].mean(0)) > 0
    got = one.spec["objects"][0]["brush_direction_deg"] - part.spec["objects"][0][
        "brush_direction_deg"]
    assert got == pytest.approx(turn, abs=1e-6)
    with pytest.raises(ValueError, match="pose_jitter_deg"):
        normalise([{"mesh": "a.ply", "label": "l", "variation": {"pose_jitter_deg": 90}},
                   {"mesh": "b.ply", "label": "r"}], base=str(tmp_path))


def test_the_recall_floor_is_honoured():
    """with_recall_floor on the rare-defect data: the dent (2 %), which the plain linear
    classifier of a worst-pair design finds in 13 % of fresh pixels, is found in at least
    the floor's 90 % of the training pixels (exactly: the quantile) and of fresh ones within
    3 binomial SE of it, paid for in the good part's recall; a floor already met changes
    nothing; a floor outside (0, 1) or an unknown class is refused."""
    from catadioptric.features.evaluation import _linear_classifier, with_recall_floor
    X, y = _rare_defect()
    Xt, yt = _rare_defect(seed=1)
    d = design(X, y, captures=2, signed=True, noise=CaptureNoise(shot=1e-4, read=1e-7),
               restarts=2, objective="worst_pair")
    W = d["patterns"] @ d["combination"]
    F, Ft = X @ W, Xt @ W
    plain = _linear_classifier(0).fit(F, y)
    assert np.mean(plain.predict(Ft)[yt == 2] == 2) < 0.5
    clf, shift = with_recall_floor(_linear_classifier(0).fit(F, y), F, y, 2, 0.9)
    assert shift > 0
    assert np.mean(clf.predict(F)[y == 2] == 2) >= 0.9
    n = int(np.sum(yt == 2))
    assert np.mean(clf.predict(Ft)[yt == 2] == 2) >= 0.9 - 3 * math.sqrt(0.9 * 0.1 / n)
    assert np.mean(clf.predict(Ft)[yt == 0] == 0) < np.mean(plain.predict(Ft)[yt == 0] == 0)
    same, none = with_recall_floor(_linear_classifier(0).fit(F, y), F, y, 0, 0.5)
    assert none == 0.0 and np.array_equal(same.predict(Ft), plain.predict(Ft))
    with pytest.raises(InputError, match="recall floor must lie"):
        with_recall_floor(plain, F, y, 2, 1.0)
    with pytest.raises(InputError, match="not among"):
        with_recall_floor(plain, F, y, 7, 0.9)


def test_a_materials_spread_from_part_to_part_has_its_stated_law():
    """part_scales: part 0 is the nominal part; over 4000 parts ln(α scale) has std s and
    the albedo scale std r (χ² bounds at 4000 draws: ± 5 %); a material's draw is one per
    part, shared by the objects of that material, other for another material; the BSDF
    handed to Mitsuba carries the nominal values times the drawn scales."""
    from catadioptric.scenes import materials
    assert materials.part_scales(0.2, 0.3, seed=0, k=0, stream=5) == {
        "albedo_scale": 1.0, "alpha_scale": 1.0}
    draws = [materials.part_scales(0.1, 0.3, seed=0, k=k, stream=5) for k in range(1, 4001)]
    la = np.log([d["alpha_scale"] for d in draws])
    ab = np.array([d["albedo_scale"] for d in draws])
    assert abs(la.mean()) < 4 * 0.3 / math.sqrt(4000) and abs(ab.mean() - 1) < 4 * 0.1 / 63
    assert la.std() == pytest.approx(0.3, rel=0.05) and ab.std() == pytest.approx(0.1, rel=0.05)
    assert materials.part_scales(0.1, 0.3, seed=0, k=7, stream=6) != draws[6]
    d = materials.bsdf("aluminium_brushed", alpha_log_std=0, alpha_scale=1.5)
    assert (d["alpha_u"], d["alpha_v"]) == pytest.approx((0.088 * 1.5, 0.13 * 1.5))
    d = materials.bsdf({"type": "diffuse", "reflectance": 0.4}, albedo_scale=0.5)
    assert d["reflectance"] == pytest.approx(0.2)


def test_another_part_of_a_spread_material_renders_with_its_drawn_albedo(tmp_path):
    """Two coplanar plates, a Lambertian one whose mean albedo spreads from part to part
    (part_albedo_rel_std 0.3) and a ceramic one without a spread: the basis series of part
    3 over that of part 0 is, on the Lambertian plate, the albedo scale recorded in part 3's
    metadata (one bounce: radiance ∝ albedo), and 1 on the other (another draw of the
    texture only). Tolerance: 4 standard errors of the ratio of the plates' mean radiance
    over pixels, each pixel's mean over all 60 caps one sample. A conductor's albedo spread
    is refused (it has none)."""
    from test_scenes import _two_plates

    from catadioptric.pipeline.instances import instance_series
    from catadioptric.pipeline.settings import load_scene_config
    from catadioptric.scenes.objects import normalise
    from catadioptric.simulator.files.exr import read_series
    toml = _two_plates(tmp_path, res=16)
    text = toml.read_text().replace(
        'material = "paint_matte"', 'material = { type = "diffuse", reflectance = 0.4 }\n'
        'variation = { albedo_rel_std = 0.0, part_albedo_rel_std = 0.3 }').replace(
        'material = "ceramic"', 'material = "ceramic"\nvariation = { alpha_log_std = 0.0, '
                                'albedo_rel_std = 0.0 }')
    toml.write_text(text)
    cfg = load_scene_config(str(toml))
    p0, p3 = instance_series(cfg, [0, 3], cache=str(tmp_path / "cache"))
    (g0, _, lab, _), (g3, _, lab3, m3) = read_series(p0), read_series(p3)
    scale = m3["object"]["objects"][0]["part"]["albedo_scale"]
    assert abs(scale - 1) > 0.05 and "part" not in m3["object"]["objects"][1]
    for cls, want in ((0, scale), (1, 1.0)):
        px = (lab == cls) & (lab3 == cls)
        a, b = g0[:, px].mean(0), g3[:, px].mean(0)
        ratio = b.mean() / a.mean()
        se = ratio * math.sqrt((a.std() / a.mean()) ** 2 + (b.std() / b.mean()) ** 2
                               ) / math.sqrt(px.sum())
        assert abs(ratio - want) < 4 * se + 1e-3, (cls, ratio, want, se)
    with pytest.raises(ValueError, match="no albedo to spread"):
        normalise([{"mesh": "a.ply", "label": "l", "material": "copper",
                    "variation": {"part_albedo_rel_std": 0.1}},
                   {"mesh": "b.stl", "label": "r"}], base=str(tmp_path))
