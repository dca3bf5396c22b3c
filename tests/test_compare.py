"""``compare``: a captured series against its simulation. The oracle is a "capture" made
as a camera would see the scene: an independent render at 8× the samples (the truth, up to
a little Monte Carlo noise) times a known gain, plus 1 % camera noise independent from
pixel to pixel; the simulation is two renders of other seeds at the usual samples, whose
difference counts their Monte Carlo noise. ``compare`` recovers the gain and finds no cap
that disagrees; the same capture with one cap of one class brightened by 30 % shows that
cap and class, and no other. The gain is a least-squares fit over every scored pixel, so
it is recovered to about the renders' relative noise (asserted within 2 %)."""
import json
import os

import numpy as np
import pytest

from clirun import run_cli
from catadioptric.simulator.files.exr import read_series, write_series

M, DELTA, RES, GAIN = 12, "25", 24, 0.37
#: two classes of hundreds of pixels each at 24² (the board's metals have a handful there)
SCENE = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                     "scenes", "suite", "two_paints.toml")


@pytest.fixture(scope="module")
def renders(tmp_path_factory):
    t = tmp_path_factory.mktemp("compare")
    for seed, spp in ((3, 32), (5, 32), (4, 256)):
        r = run_cli("render", "--scene", SCENE, "--res", RES, "--spp", spp, "--patterns",
                    f"basis:{M}", "--delta", DELTA, "--seed", seed, "--out", t / f"s{seed}.exr",
                    "--quiet")
        assert r.returncode == 0, r.stderr
    return t


def _capture(t, name, *, boost=None):
    G, names, labels, meta = read_series(str(t / "s4.exr"))
    C = GAIN * G.astype(np.float64)
    C *= 1 + 0.01 * np.random.default_rng(11).standard_normal(C.shape)  # the camera
    if boost is not None:
        cap, cls = boost
        C[cap][labels == cls] *= 1.3
    write_series(t / name, C.astype(np.float32), names, labels=labels,
                 metadata={**meta, "method": "captured"})
    return t / name, meta["classes"]


def _compare(t, captured, out):
    r = run_cli("compare", "--captured", captured, "--simulated", t / "s3.exr", t / "s5.exr",
                "--out", out, "--quiet")
    assert r.returncode == 0, r.stderr
    with open(out / "compare.json", encoding="utf-8") as f:
        return json.load(f)


def test_a_capture_of_the_same_scene_agrees_after_one_gain(renders, tmp_path):
    captured, _ = _capture(renders, "agree.exr")
    c = _compare(renders, captured, tmp_path / "a")
    assert c["gain"] == pytest.approx(GAIN, rel=0.02)
    assert c["disagree"] == [], c["disagree"]
    for name in ("residuals.exr", "residual_rms.png", "cap_ratios.png"):
        assert (tmp_path / "a" / name).is_file()


def test_one_cap_of_one_class_off_is_found_and_nothing_else(renders, tmp_path):
    captured, classes = _capture(renders, "boost.exr", boost=(5, 0))
    c = _compare(renders, captured, tmp_path / "b")
    assert [(d["cap"], d["class"]) for d in c["disagree"]] == [(5, classes[0])], c["disagree"]
    assert c["disagree"][0]["ratio"] == pytest.approx(1.3, abs=0.06)


def test_series_of_other_caps_or_sizes_are_refused(renders, tmp_path):
    r = run_cli("render", "--scene", SCENE, "--res", 16, "--spp", "4", "--patterns",
                f"basis:{M}", "--delta", DELTA, "--out", tmp_path / "small.exr", "--quiet")
    assert r.returncode == 0, r.stderr
    r = run_cli("compare", "--captured", renders / "s4.exr", "--simulated",
                tmp_path / "small.exr", "--out", tmp_path / "c", "--quiet")
    assert r.returncode == 2 and "--res 24" in r.stderr, r.stderr
    r = run_cli("compare", "--captured", renders / "s4.exr", "--simulated", renders / "s3.exr",
                renders / "s3.exr", "--out", tmp_path / "c", "--quiet")
    assert r.returncode == 2 and "same seed" in r.stderr, r.stderr
    assert not (tmp_path / "c").exists()


def test_the_report_shows_a_comparison(renders, tmp_path):
    """The report's section (``report --compare DIR``): the gain, the class whose cap
    disagrees with that cap named, the others none, and the chart embedded."""
    from catadioptric.demo.report_html import compare_section
    captured, classes = _capture(renders, "boost2.exr", boost=(5, 0))
    c = _compare(renders, captured, tmp_path / "r")
    html = compare_section([(str(tmp_path / "r"), c)])
    assert f"gain {c['gain']:.4g}" in html
    rows = {name: html.split(f"<td>{name}</td>", 1)[1].split("</tr>", 1)[0] for name in classes}
    assert "<td>5</td>" in rows[classes[0]] and "none" in rows[classes[1]]
    assert "data:image/png;base64," in html
    assert compare_section([]) == ""
