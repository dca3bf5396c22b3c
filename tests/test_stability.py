"""Stability maps: the capture model against its own prediction, each boundary pinned by a
fast computation, the quick command end to end, and bad input."""
import json
import math
import os

import numpy as np
import pytest

from catadioptric.stability.basis import SMOOTH_PATTERNS, band_coverage, truncation_error
from catadioptric.stability.camera import map_camera, map_cancellation
from catadioptric.stability.config import StabilityConfig
from catadioptric.stability.fda import map_clustering, map_fda
from catadioptric.stability.projector import map_projector
from catadioptric.stability.rendered import crossing, holdout_accuracy, render_scene
from catadioptric.simulator.capture.budget import Sensor, capture, predicted_variance
from clirun import run_cli

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def cli(*args):
    return run_cli(*args)  # in this process (tests/clirun.py)


def test_capture_noise_matches_its_prediction():
    """Shot + read noise, frames split at the full well: the sample variance over 2·10⁵
    pixel draws (relative SE ≈ √(2/n) = 0.3 %) is within 2 % of the prediction, and the mean
    is unbiased within 4 SE, for a dim and a saturating capture."""
    rng = np.random.default_rng(0)
    sensor = Sensor(full_well=2000.0, read_noise=10.0, adc_bits=12)
    for R, t in ((0.01, 1.0), (3.0, 2.0)):  # dim; bright: 6 full wells → 7 frames
        img = capture(np.full(1000, R), t=t, sensor=sensor, r_ref=1.0, rng=rng, draws=200)
        var = predicted_variance(np.full(1, R), t=t, sensor=sensor, r_ref=1.0)[0]
        assert img.var() == pytest.approx(var, rel=0.02)
        assert abs(img.mean() - R) < 4 * math.sqrt(var / img.size)


def test_crossing_interpolates_in_log_x():
    c = crossing([1, 10, 100], [0.1, 0.0 + 0.05, -0.1], [0.01, 0.01, 0.01])
    assert 10 < c["value"] < 100 and c["range"][0] <= c["value"] <= c["range"][1]
    assert crossing([1, 10], [0.1, 0.2], [0.01, 0.01]) is None


@pytest.fixture(scope="module")
def rendered():
    from catadioptric.pipeline.settings import load_scene_config
    sc = StabilityConfig.quick(resolution=32, series_spp=128)
    # the maps' own logic, pinned on the distant rung (the command's default, the device
    # rung, is test_stability_quick_command's)
    return render_scene(load_scene_config().replace(render={"rung": "distant"}), sc), sc


def test_read_noise_boundary_brackets(rendered):
    """(a) pinned: with a small full well, at a read noise far below the boundary the
    optical FDA beats uniform light, far above it loses; each by more than 3 SE of the
    difference over 20 draws."""
    rd, sc = rendered
    sc = StabilityConfig.quick(read_noise=(0.5, 512.0), full_well=(1e3,), draws=20)
    r = map_camera(rd, sc)
    low, high = r["grid"]
    for p, sign in ((low, 1), (high, -1)):
        d = p["accuracy"]["fda_optical"][0] - p["accuracy"]["uniform"][0]
        se = math.hypot(p["accuracy"]["fda_optical"][1], p["accuracy"]["uniform"][1])
        assert sign * d > 3 * se, (p["read_noise"], d, se)
    assert r["boundary"]["value"] is not None and 0.5 < r["boundary"]["value"] < 512
    # the multiplexing gain: optical captures beat noisy basis captures when read noise
    # dominates, measured within 10 % of the capture model's prediction
    g = high["fda_multiplexing_gain"][0]
    pred = (high["snr_predicted"]["fda_1"]["optical"]
            / high["snr_predicted"]["fda_1"]["digital"])
    assert g > 3 and g == pytest.approx(pred, rel=0.1)


def test_cancellation_snr_matches_the_capture_model(rendered):
    """(e) pinned: for every ± pattern, side and regime the measured score SNR equals the
    capture model's prediction within its noise (the estimator's own bias, 3/(4N) relative
    for N ≈ 600 scored pixels, is added).

    The noise bound: each row's SE is itself estimated from 20 draws, so its deviation is
    Student-t with 19 degrees of freedom, and the test asks it of every row at once
    (20 rows): the bound is the t quantile at a family-wise false-alarm rate of 10⁻³
    (Bonferroni), ≈ 5.2 SE. A fixed 4 SE per row failed on a CPU whose float32 renders
    moved two of the 20 rows to 4.1 and 4.3 SE (seed 1; seeds 2–8 on the same renders: at
    most 3.1, mean z +0.3, i.e. no bias beyond the estimator's). The rows' SE is 0.6–1.1 %
    of the SNR, so the bound is 3–6 %; the test also asserts it stays below 8 %."""
    from scipy import stats
    rd, _ = rendered
    sc = StabilityConfig.quick()
    r = map_cancellation(rd, sc)
    assert len(r["rows"]) >= 4 * 2 * 2
    k = stats.t.ppf(1 - 1e-3 / (2 * len(r["rows"])), sc.draws - 1)
    for row in r["rows"]:
        tol = k * row["se"] / row["snr_predicted"] + 0.75 / rd.y.size
        assert abs(row["ratio"] - 1) < tol, row
        assert tol < 0.08, row  # the bound stays tight: a model error of 8 % always fails
    low = r["boundary"]["lowest_optical_snr"]
    assert low["snr_measured"] == min(x["snr_measured"] for x in r["rows"]
                                      if x["side"] == "optical"
                                      and x["regime"] == "read-noise-limited")


def test_projector_boundary(rendered):
    """(b) pinned: 4-bit quantisation puts the optical scores off by more than 12-bit
    quantisation does, and a 10 % gamma mismatch by more than none (0 by construction)."""
    rd, sc = rendered
    r = map_projector(rd, StabilityConfig.quick(bits=(4, 12), gamma_mismatch=(0.0, 0.1)))
    e4, e12 = (x["max_score_error"] for x in r["bits"])
    assert e4 > 4 * e12 and e4 > 0.01
    g0, g10 = (x["max_score_error"] for x in r["gamma"])
    assert g0 == 0.0 and g10 > 0.01


def test_fda_conditioning_and_clustering(rendered):
    """(d) FDA trained on 5 pixels per class is worse and less stable than on all pixels;
    (g) the boundary structure is there and k-means restarts are reported."""
    rd, sc = rendered
    r = map_fda(rd, StabilityConfig.quick(train_per_class=(5, 0), shrinkage=(0.0, 0.3),
                                          duplicates=(0,)))
    few, full = r["train_per_class"]
    assert few["loading_angle_deg"] > full["loading_angle_deg"]
    assert few["accuracy"] <= full["accuracy"] + 3 * max(few["se"], 0.005)
    assert set(r["fda_1_vs_uniform"]) >= {"uniform", "fda_1", "class_share", "explanation"}
    g = map_clustering(rd, StabilityConfig.quick(kmeans_init=(1,), kmeans_seeds=3,
                                                 imbalance=(1.0, 30.0)))
    assert g["restarts"][0]["n_init"] == 1 and 0 <= g["imbalance"][0]["minority_recall"] <= 1


def test_basis_coverage_and_truncation():
    """(f) coverage grows with δ; cos²θ is reproduced better by larger caps (the span of
    non-overlapping narrow caps leaves most of the band at zero)."""
    from catadioptric.simulator.optics.geometry import DeviceGeometry
    from catadioptric.simulator.optics.patterns import BasisPatterns
    g = DeviceGeometry()
    narrow, wide = (BasisPatterns.regular(g, m=60, delta_deg=d) for d in (10.0, 30.0))
    assert band_coverage(narrow) < 0.3 < band_coverage(wide)
    f = SMOOTH_PATTERNS["cos²θ"]
    assert truncation_error(wide, f) < truncation_error(narrow, f)


def test_holdout_accuracy_is_chance_on_noise():
    """An oracle for the classifier: on pure noise k-means is at chance (1/k ± 4 SE)."""
    rng = np.random.default_rng(1)
    y = np.repeat([0, 1], 500)
    train = rng.random(1000) < 0.5
    acc = holdout_accuracy(rng.standard_normal((1000, 2)), y, train)
    assert abs(acc - 0.5) < 4 * math.sqrt(0.25 / (~train).sum()) + 0.02


def test_stability_quick_command(tmp_path):
    out = tmp_path / "st"
    r = cli("stability", "--quick", "--out", str(out), "--quiet")
    assert r.returncode == 0, r.stderr
    s = json.loads((out / "stability.json").read_text())
    assert set(s["boundaries"]) == set("abcdefg")
    for letter, b in s["boundaries"].items():
        assert {"axis", "method", "value", "uncertainty"} <= set(b), letter
    for png in os.listdir(out):
        assert not png.endswith(".tmp")
    assert len([f for f in os.listdir(out) if f.endswith(".png")]) == 7
    # the run time is recorded, not asserted: a wall-clock bound fails under load (the
    # quick run takes ≈ 40 s on an idle 2-core machine; the README gives the measurement)
    assert s["timings_s"]["total"] > 0 and set("abcdefg") <= set(s["timings_s"])
    t = json.loads((out / "rung_errors.json").read_text())["table"]
    assert t and all(v for v in t.values())
    # (c) pinned: a longer focal length means less parallax, so the distant rung is closer
    # to the device (full run: 0.37 vs 0.50 at 8 mm). The renders are deterministic; the
    # error is an RMS over ≈ 600 pixels × 30 caps with the render noise removed, so its
    # own uncertainty (≈ noise/√N ≈ 0.001) is far below the 0.1 difference measured here.
    assert t["75"]["0.2"]["7"] < t["35"]["0.2"]["7"] - 0.03


@pytest.mark.parametrize("args, word", [
    (["--read-noise", ""], "--read-noise"),
    (["--read-noise", "-1"], "read_noise"),
    (["--bits", "0,8"], "bits"),
    (["--bits", "17"], "bits"),
    (["--maps", "az"], "maps"),
    (["--draws", "5"], "draws"),
    (["--full-well", "nan"], "full_well"),
])
def test_bad_input(tmp_path, args, word):
    out = tmp_path / "st"
    r = cli("stability", "--quick", "--out", str(out), *args)
    assert r.returncode == 2 and word in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert not out.exists()
