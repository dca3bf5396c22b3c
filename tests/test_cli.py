"""The command line: a tiny end-to-end demo, and clear errors for bad input."""
import json
import os

import numpy as np
import pytest
from clirun import run_cli

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def run(*args):
    return run_cli(*args)  # in this process (tests/clirun.py)


def test_demo_end_to_end(small_demo):
    """``demo`` then ``report`` on the default scene at small settings (the session's run,
    tests/conftest.py; the browser test reads the same folder)."""
    out = small_demo
    s = json.loads((out / "demo_summary.json").read_text())  # the demo's own summary
    assert s["classes"] == ["substrate", "silver", "gold"]
    assert set(s["optical_vs_digital"]) == {"fda_1", "fda_2", "pca_1", "pca_2", "pca_3"}
    # optical = image-space within the bound derived from the two renders of each side
    # (catadioptric.features.optical.optical_check: the mean squared difference within 4 standard errors
    # of the two-render noise of the means)
    for name, c in s["optical_vs_digital"].items():
        assert c["passed"] and c["relative_rms"] <= c["bound"], (name, c)
        assert c["bound"] < 1.0, (name, c)  # the scores carry signal above the noise
    assert s["optical_check_passed"]
    assert set(s["accuracy"]) >= {"uniform", "fda", "pca"}
    assert list(s["accuracy"]["fda"]) == ["2", "4"]  # l = 1, 2 discriminants: 2 images each
    for curve in s["accuracy"].values():
        for acc in curve.values():
            assert 0.0 <= acc <= 1.0
    assert s["timings_s"]["render_series"] > 0
    # per-class recall, weighted by the classes' pixel shares, is the pooled accuracy of
    # the same cross-validation (FDA with all discriminants: 4 images)
    share = {c: n / s["pixels"]["scored"] for c, n in s["pixels"]["per_class"].items()}
    for method, key in (("uniform", "1"), ("fda", "4")):
        rec = s["recall"][method]
        assert set(rec) == set(s["classes"])
        assert sum(share[c] * rec[c] for c in rec) == pytest.approx(
            s["accuracy"][method][key], abs=2e-4)  # both rounded to 4 decimals
    for png in ("uniform.png", "fda_scores.png", "fda_joint_histogram.png",
                "fda_segmentation.png"):
        assert (out / png).stat().st_size > 1000
    assert not [p for p in os.listdir(out) if ".tmp" in p]  # atomic writes left no temp
    assert s["versions"]["mitsuba"].startswith("3.9")

    # the report: the full experiment on the same series (reused, not re-rendered)
    s = json.loads((out / "summary.json").read_text())
    assert set(s["accuracy"]) == {"uniform", "fda", "pca", "nmf", "fs", "basis_all"}
    assert len(s["accuracy"]["fs"]) == 3 and len(s["accuracy"]["nmf"]) == 2  # l = 1..3, 1..2
    assert {c["claim"] for c in s["claims"]} >= {"optical and image-space scores agree"}
    assert set(s["cross_object"]["accuracy"]) >= {"fda", "pca", "fs", "uniform", "design",
                                                  "design_instances"}
    assert s["timings_s"]["report_demo_or_reuse"] < 5  # the demo's series was reused
    # the budget study: every method at 2 and 4 captures, with no more captures than allowed
    st = s["budget_study"]
    assert set(st["accuracy"]) == {"2", "4"}
    for k, by_method in st["accuracy"].items():
        assert set(by_method) == {"uniform", "fda", "fda_noise", "design", "design_signed"}
        assert all(r["captures"] <= int(k) and 0 < r["kmeans"] <= 1 for r in by_method.values())
    assert np.array(st["designs"]["4"]["patterns"]).shape == (4, 30)
    page = (out / "report.html").read_text()
    assert "Patterns designed at a photon budget" in page
    assert "The patterns designed at the budget" in page  # the figure, embedded
    assert "data:image/png;base64," in page and "http://" not in page and "https://" not in page


def test_demo_device_rung(tmp_path):
    """The slice at the default rung, auto, which for the default board is the device:
    series and optical images through projector, lens and mirror (camera side), with the
    gap to a distant-rung series beside them."""
    out = tmp_path / "dev"
    r = run("demo", "--out", str(out), "--res", "24", "--spp", "16",
            "--optical-spp", "64",
            "--series-spp", "128", "--m", "12", "--delta", "25", "--quiet")
    assert r.returncode == 0, r.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["rung"] == "device" and s["scene"]["optics"]["mirror_alpha"] == 0.2
    assert s["rung_choice"]["rung"] == "device" and "object radius" in s["rung_choice"]["why"]
    assert set(s["optical_vs_digital"]) >= {"fda_1", "fda_2", "pca_1"}
    for name, c in s["optical_vs_digital"].items():
        assert c["passed"], (name, c)
    gap = s["gap_to_distant"]
    assert gap["series_relative_rms"] > 0 and 0.5 < gap["per_basis_mean_ratio"]["min"]
    assert set(gap["accuracy_fda_all"]) == {"images", "device", "distant"}


@pytest.mark.parametrize("args, word", [
    (("demo", "--res", "0"), "--res"),
    (("demo", "--spp", "many"), "--spp"),
    (("demo", "--delta", "200", "--res", "8"), "delta_deg"),
    (("demo", "--rung", "moon"), "--rung"),
    (("frobnicate",), "invalid choice"),
])
def test_bad_input_is_one_clear_line(args, word, tmp_path):
    r = run(*args, "--out", str(tmp_path / "x")) if args[0] == "demo" else run(*args)
    assert r.returncode != 0
    assert word in r.stderr
    assert "Traceback" not in r.stderr


def test_claims_with_two_classes_are_checked_at_fdas_own_image_count():
    """With c = 2 classes FDA has one discriminant (2 images): the paper's "FDA with 4
    images is best" is checked at 2 images, not failed for want of a 4-image entry; the
    margin is tested against 2 SE of the difference (binomial SE at n pixels)."""
    from catadioptric.demo.studies import check_claims
    ok = {"passed": True, "relative_rms": 0.01, "bound": 0.02}
    acc = {"uniform": {"1": 0.53}, "fda": {"2": 0.97}, "pca": {"1": 0.53, "3": 0.531}}
    c1 = check_claims(acc, 8000, {"fda_1": ok})[0]
    assert c1["fda"] == {"images": 2, "accuracy": 0.97} and c1["holds"] and c1["significant"]
    assert "2 images" in c1["note"]
    acc = {"uniform": {"1": 0.94}, "fda": {"2": 0.92, "4": 0.95}, "pca": {"3": 0.951}}
    c1 = check_claims(acc, 8000, {"fda_1": ok})[0]
    assert c1["fda"]["images"] == 4 and not c1["holds"] and "note" not in c1
