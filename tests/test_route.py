"""Designed patterns through the device, end to end, as a user walks it: the README's quick
start (render → fit → render → score, and design → render → score → inspect) run exactly as
written, and a design rendered and scored on ``two_paints``. The accuracy printed on the
user's route must be the design's own evaluation within its standard error (binomial, over
the scored pixels), and inspect on the design's own series and seed must give the numbers
the design recorded."""
import json
import math
import os
import re
import shlex

import numpy as np
import pytest

from clirun import ROOT, run_cli

#: the flags whose value is a file or folder of the route (relative to its folder; design's
#: --captures is a number)
PATH_FLAGS = {"--out", "--series", "--patterns", "--weights", "--captures", "--scene"}


def _readme_route():
    """The quick start's command lines (every ``sh`` block between the route markers, in
    order) and the second board's scene file, from the README."""
    text = open(os.path.join(ROOT, "README.md"), encoding="utf-8").read()
    route = re.search(r"<!-- route:begin -->(.*?)<!-- route:end -->", text, re.S).group(1)
    blocks = re.findall(r"```sh\n(.*?)```", route, re.S)
    scene = re.search(r"<!-- route:scene -->\s*```toml\n(.*?)```", text, re.S).group(1)
    lines = [shlex.split(line.split("#", 1)[0]) for block in blocks
             for line in block.splitlines() if line.strip()]
    scene = "\n".join(line.strip() for line in scene.splitlines()) + "\n"
    return lines, scene


def _in(folder, argv):
    """The command line with its file arguments in ``folder`` (the README's cwd)."""
    out = list(argv)
    for i, a in enumerate(out[:-1]):
        if a in PATH_FLAGS and not (out[i + 1].startswith("basis:") or out[i + 1].isdigit()):
            out[i + 1] = str(folder / out[i + 1])
    return out


def _se(p, n):
    """The SE the tool prints (binomial, Agresti–Coull: not 0 at an accuracy of 1)."""
    from catadioptric.features.evaluation import binomial_se
    return binomial_se(p, n)


def test_the_readme_route_runs_as_written(tmp_path):
    """Every line of the README's quick start succeeds. The fit path: ``score`` on the
    rendered FDA patterns gives the recorded classifiers' accuracy on the series' own pixels
    (``classifier.training``) within 1 SE and ``fit``'s cross-validated accuracy within 3 SE
    (measured at 32²: within 0 and 1.6 SE), over the same pixels and class names. The design
    path: ``score`` on the rendered captures gives the design's cross-validated k-means
    accuracy within 1 SE (the tolerance the issue states; the measured gap at 32² is ≈ 0.3
    SE); ``inspect`` on the design's own series and seed reproduces the recorded
    ``classifier.training`` to every digit; the design's optical check (auto below 64²)
    passed; part A's design classifies part B."""
    lines, scene = _readme_route()
    assert [a[:2] for a in lines] == [["catadioptric", c] for c in (
        "render", "fit", "render", "score", "design", "render", "score", "inspect",
        "render", "inspect")]
    assert all("--res" not in a or a[a.index("--res") + 1] == "32"
               for a in lines if a[1] == "render")  # the quick start's small size
    (tmp_path / "board2.toml").write_text(scene)
    for argv in lines:
        r = run_cli(*_in(tmp_path, argv[1:]))
        assert r.returncode == 0, (argv, r.stderr)
    # render → fit → render → score
    f = json.loads((tmp_path / "fda.json").read_text())
    fs = json.loads((tmp_path / "fda_scores" / "scores.json").read_text())
    n = f["classifier"]["training"]["pixels"]
    assert fs["pixels"] == n > 0 and f["classifier"]["fitted_on_pixels"] == n
    assert set(fs["recall"]["kmeans"]) == {"substrate", "silver", "gold"}
    for clf in ("kmeans", "linear"):
        got = fs["accuracy"][clf]["value"]
        assert 0 < got <= 1, (clf, got)
        train = f["classifier"]["training"]["accuracy"][clf]["value"]
        assert abs(got - train) <= _se(train, n), (clf, got, train)
        cv = f["evaluation"]["accuracy"][clf]
        assert abs(got - cv) <= 3 * _se(cv, n), (clf, got, cv)
    assert (tmp_path / "fda_scores" / "fda_1.png").stat().st_size > 1000
    # design → render → score → inspect
    d = json.loads((tmp_path / "design.json").read_text())
    ev = d["evaluation"]
    n = ev["pixels"]
    design_acc = ev["methods"]["design"]["kmeans"]
    sc = json.loads((tmp_path / "scores" / "scores.json").read_text())
    assert sc["pixels"] == n
    got = sc["accuracy"]["kmeans"]["value"]
    assert abs(got - design_acc) <= _se(design_acc, n), (got, design_acc, _se(design_acc, n))
    assert set(sc["recall"]["kmeans"]) == {"substrate", "silver", "gold"}  # class names
    own = json.loads((tmp_path / "own" / "inspect.json").read_text())
    train = d["classifier"]["training"]
    assert own["accuracy"] == train["accuracy"] and own["recall"] == train["recall"]
    assert d["optical_check"]["passed"], d["optical_check"]
    # the renders' own noise against the capture noise, per feature of the design
    ratio = d["optical_check"]["render_to_capture_noise"]
    assert len(ratio) == len(d["combination"][0]) and all(r > 0 for r in ratio), ratio
    assert d["optical_check"]["render_noise_dominates"] == any(r > 1 for r in ratio)
    assert (tmp_path / "scores" / "segmentation_kmeans.png").stat().st_size > 1000
    b2 = json.loads((tmp_path / "board2" / "inspect.json").read_text())
    assert b2["inspected"]["how"].startswith("captures rendered")
    # another board's substrate, silver and gold: part A's patterns and centres still
    # separate them (measured 0.97–0.98 at 32²; uniform light gives ≈ 0.93 on these boards)
    assert b2["accuracy"]["kmeans"]["value"] > 0.93, b2["accuracy"]
    assert (tmp_path / "board2" / "segmentation_linear.png").is_file()


def test_a_design_on_two_paints_rendered_and_scored_reproduces_its_evaluation(tmp_path):
    """``two_paints`` (the suite's glossy paints, on the device rung): a design of 2
    captures rendered through the device and scored with its recorded classifier is within
    the noise of the two numbers' difference of its own cross-validated evaluation, for
    k-means and the linear classifier, and above 0.99. Both are estimates over the same 784
    pixels with noise of their own (the simulated captures of the evaluation, the rendered
    ones): their difference's SE is √2 times the SE the tool prints. At this ceiling the
    counts are small: with the full transport the evaluation misses 2 pixels, the rendered
    captures none (0.0026, 1.01 printed SE, 0.71 of the difference's)."""
    scene = os.path.join(ROOT, "scenes", "suite", "two_paints.toml")
    common = ["--scene", scene, "--res", "32", "--quiet"]
    s, w, c = tmp_path / "s.exr", tmp_path / "w.json", tmp_path / "c.exr"
    assert run_cli("render", "--patterns", "basis:60", "--out", s, *common).returncode == 0
    r = run_cli("design", "--series", s, "--captures", "2", "--check-optical", "off",
                "--out", w, "--quiet")
    assert r.returncode == 0, r.stderr
    r = run_cli("render", "--patterns", w, "--out", c, *common)
    assert r.returncode == 0, r.stderr
    r = run_cli("score", "--series", c, "--out", tmp_path / "sc", "--quiet")
    assert r.returncode == 0, r.stderr
    d = json.loads(w.read_text())
    sc = json.loads((tmp_path / "sc" / "scores.json").read_text())
    n = d["evaluation"]["pixels"]
    for clf in ("kmeans", "linear"):
        want = d["evaluation"]["methods"]["design"][clf]
        got = sc["accuracy"][clf]["value"]
        assert abs(got - want) <= np.sqrt(2) * _se(want, n), (clf, got, want)
        assert got > 0.99 and want > 0.99, (clf, got, want)


def test_render_replays_the_capture_model_and_flags_override_it(tmp_path):
    """``render --patterns design.json`` captures every capture with its recorded exposure
    and frames (the metadata says so, source by source); ``--budget`` splits again; a
    capture rendered under flags is refused by ``inspect`` (another capture model)."""
    from catadioptric.simulator.files.exr import read_series
    scene = os.path.join(ROOT, "scenes", "suite", "two_paints.toml")
    common = ["--scene", scene, "--res", "12", "--delta", "25", "--quiet"]
    s, w = tmp_path / "s.exr", tmp_path / "w.json"
    assert run_cli("render", "--patterns", "basis:12", "--spp", "8", "--out", s,
                   *common).returncode == 0
    r = run_cli("design", "--series", s, "--captures", "2", "--no-evaluation",
                "--check-optical", "off", "--folds", "2", "--out", w, "--quiet")
    assert r.returncode == 0, r.stderr
    d = json.loads(w.read_text())
    for budget, name in ((None, "a.exr"), (240.0, "b.exr")):
        extra = [] if budget is None else ["--budget", str(budget)]
        r = run_cli("render", "--patterns", w, "--spp", "4", "--out", tmp_path / name,
                    *extra, *common)
        assert r.returncode == 0, r.stderr
        meta = read_series(tmp_path / name)[3]
        used = meta["camera_model"]
        for c in d["capture_model"]["captures"]:
            u = used["captures"][c["name"]]
            if budget is None:
                assert (u["exposure_t_fw"], u["frames"]) == (c["exposure_t_fw"], c["frames"])
            else:  # 4× the budget: 4× the exposure, the frames from the recorded peak
                assert u["exposure_t_fw"] == pytest.approx(4 * c["exposure_t_fw"])
                assert u["frames"] == max(1, math.ceil(
                    c["peak"] * u["exposure_t_fw"] / (0.95 * d["capture_model"]["r_ref"])))
        assert used["sources"]["budget_t_fw"] == ("weights file" if budget is None else "flag")
        assert used["sources"]["full_well_e"] == "weights file"
    # per pattern (each projector image through the device, the file's projector in the
    # scene): the same capture model, so inspect takes it; its captures agree with the
    # one-pass ones within their noise (the per-pattern render's own, from two seeds)
    from catadioptric.simulator.files.exr import read_series as rs
    pp = []
    for seed in ("1", "2"):
        r = run_cli("render", "--patterns", w, "--method", "per-pattern", "--spp", "16",
                    "--seed", seed, "--out", tmp_path / f"p{seed}.exr", *common)
        assert r.returncode == 0, r.stderr
        meta = rs(tmp_path / f"p{seed}.exr")[3]
        assert meta["method"] == "per-pattern"
        assert meta["camera_model"]["rendered_as"].startswith("each capture's projector")
        assert (meta["projector_model"]["bits"], meta["projector_model"]["gamma"]) == (8, 2.2)
        pp.append(rs(tmp_path / f"p{seed}.exr")[0].astype(float))
    one = rs(tmp_path / "a.exr")[0].astype(float)
    lab = rs(tmp_path / "a.exr")[2] >= 0
    # the class-pooled means over the scored pixels: within 4× the two seeds' difference
    # (≈ 2.8 standard errors of each seed's mean, the noise estimate of the two renders)
    # plus 5 % for what the estimators do differently (the projector raster's partial cells
    # at the caps' edges, quantised by the 8-bit projector, against cap-exact weights)
    for j in range(one.shape[0]):
        a, b, o = (x[j][lab].mean() for x in (pp[0], pp[1], one))
        assert abs(0.5 * (a + b) - o) < 0.05 * o + 4 * abs(a - b), (j, a, b, o)
    r = run_cli("inspect", "--weights", w, "--captures", tmp_path / "p1.exr", "--out",
                tmp_path / "insp", "--quiet")
    assert r.returncode == 0, r.stderr
    r = run_cli("inspect", "--weights", w, "--captures", tmp_path / "b.exr", "--out",
                tmp_path / "ins")
    assert r.returncode == 2 and "another capture model" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and not (tmp_path / "ins").exists()
    r = run_cli("inspect", "--weights", w, "--captures", tmp_path / "a.exr", "--out",
                tmp_path / "ins", "--quiet")
    assert r.returncode == 0, r.stderr
    rep = json.loads((tmp_path / "ins" / "inspect.json").read_text())
    assert rep["pixels"] == sum(rep["pixels_per_class"].values()) > 0
    assert np.isfinite(rep["accuracy"]["kmeans"]["value"])
