"""The real device's route in docs/device.md, run exactly as written, in one folder: a device
built other than assumed (the mirror 2 % long in focal length, rougher, the projector's γ
2.0 for 2.2) rendered as the bench's stand-in, its captures of the board and of the
calibration target (0.3 mm off F) written as 16-bit PNGs with a black level and masks, and
a ramp; imported, the device calibrated from the target's (each unknown recovered within
:data:`TRUTH`'s tolerance), the board compared with the nominal simulation and with the
device as fitted (fewer caps disagree), a design made on the captured series and exported
as projector images. Checked on the way:
the import is the render again up to the black level's subtraction and the gain, with
the shot noise the example drew (its relative RMS against the render within 10 % of the
Poisson prediction), ``compare`` recovers one
gain and names the caps that the 2 % longer mirror moves beyond 2 %, the design is
evaluated, and the export holds one 16-bit image per capture."""
import json
import os
import re
import shlex
import textwrap

import numpy as np

from clirun import ROOT, run_cli
from catadioptric.simulator.files.exr import read_series
from catadioptric.simulator.files.images import read_png


#: the flags whose values are files or folders of the route (relative to its folder)
PATH_FLAGS = {"--scene", "--out", "--labels", "--dark", "--captured", "--simulated",
              "--series", "--patterns", "--ramp", "--apply-to"}
#: what the calibration must recover in the example (the bench: f 51 mm, α 0.25, the
#: target 0.3 mm off along x, γ 2.0) and within what: the worst error of four noise draws
#: in benchmarks/results/calibration.json (AMD EPYC) times 1.6 or more (tilt and α: 1.6;
#: measured on the full transport, 2026-12-24)
TRUTH = {"focal_length_mm": (51.0, 0.2), "mirror_alpha": (0.25, 0.02),
         "offset_x_mm": (0.3, 0.02), "offset_y_mm": (0.0, 0.02), "tilt_x_deg": (0.0, 0.2),
         "tilt_y_deg": (0.0, 0.2)}


def _in(folder, argv):
    """The command line with its files in ``folder`` (run_cli runs in the repository): the
    values of PATH_FLAGS (all of them, for --simulated's two) and import's positional
    captures."""
    out, path_values = [argv[0]], argv[0] == "import"
    for a in argv[1:]:
        if a.startswith("--"):
            path_values = a in PATH_FLAGS
            out.append(a)
        elif path_values and not a.startswith("basis:"):
            out.append(str(folder / a))
        else:
            out.append(a)
    return out


def _steps():
    """(kind, text[, file]) of every block between the markers, in order."""
    text = open(os.path.join(ROOT, "docs", "device.md"), encoding="utf-8").read()
    route = re.search(r"<!-- device:begin -->(.*?)<!-- device:end -->", text, re.S).group(1)
    steps = []
    for m in re.finditer(r"(<!-- device:(scene (\S+)|python) -->\s*)?```(\w+)\n(.*?)```",
                         route, re.S):
        body = textwrap.dedent(m.group(5))
        if m.group(4) == "toml":
            steps.append(("file", body, m.group(3)))
        elif m.group(4) == "python":
            steps.append(("python", body))
        else:
            steps += [("sh", line) for line in body.splitlines() if line.strip()]
    return steps


def test_the_device_route_runs_as_written(tmp_path, monkeypatch):
    steps = _steps()
    assert [s[0] for s in steps] == ["file", "sh", "python", "sh", "sh", "file", "sh"] + [
        "sh"] * 8
    monkeypatch.chdir(tmp_path)
    for step in steps:
        if step[0] == "file":
            (tmp_path / step[2]).write_text(step[1])
        elif step[0] == "python":
            exec(compile(step[1], "docs/device.md", "exec"), {"__name__": "device_route"})
        else:
            argv = shlex.split(step[1])
            assert argv[0] == "catadioptric", argv
            r = run_cli(*_in(tmp_path, argv[1:]), "--quiet")
            assert r.returncode == 0, (argv, r.stderr)
    built, _, labels, _ = read_series(str(tmp_path / "built.exr"))
    G, _, lab, meta = read_series(str(tmp_path / "captured.exr"))
    assert meta["method"] == "captured" and len(meta["captured"]["files"]) == 60
    scored = lab >= 0
    assert np.array_equal(lab[scored], labels[scored])
    g = float(np.sum(G[:, scored] * built[:, scored]) / np.sum(built[:, scored] ** 2))
    rel = np.sqrt(np.mean((G[:, scored] - g * built[:, scored]) ** 2)) / np.sqrt(
        np.mean((g * built[:, scored]) ** 2))
    # the shot noise the example drew (Poisson, variance = the level) over the signal
    levels = built[:, scored].astype(np.float64) * 40000.0 / built.max()
    predicted = np.sqrt(np.mean(levels + 800.0)) / np.sqrt(np.mean(levels ** 2))
    assert abs(rel / predicted - 1) < 0.1, (rel, predicted)
    cal = json.loads((tmp_path / "calibration" / "calibration.json").read_text())
    for name, (want, tol) in TRUTH.items():
        assert abs(cal["fit"]["values"][name] - want) <= tol, (name, cal["fit"]["values"])
    assert abs(cal["gamma"]["true_gamma"] - 2.0) <= 0.005, cal["gamma"]
    assert cal["fit"]["rms_fitted"] < cal["fit"]["rms_assumed"]
    from catadioptric.pipeline.settings import load_scene_config
    fitted = load_scene_config(str(tmp_path / "calibration" / "nominal_calibrated.toml"))
    built = load_scene_config(str(tmp_path / "calibration" / "nominal_as_built.toml"))
    assert fitted.device.focal_length_mm == cal["fit"]["values"]["focal_length_mm"]
    assert fitted.device.true_focal_length_mm is None and fitted.device.rim_radius_mm == 100
    assert built.device.focal_length_mm == 50 and built.projector.gamma == 2.2
    assert built.optics.true_mirror_alpha == cal["fit"]["values"]["mirror_alpha"]
    nominal = json.loads((tmp_path / "compare_nominal" / "compare.json").read_text())
    c = json.loads((tmp_path / "compare" / "compare.json").read_text())
    assert c["gain"] > 0 and c["se_from"].endswith("two simulations")
    # the device as built shows against the nominal simulation, far less against the fit
    assert len(nominal["disagree"]) > 20, nominal["disagree"]
    assert len(c["disagree"]) < len(nominal["disagree"]) / 3, c["disagree"]  # measured: 0 of 75
    d = json.loads((tmp_path / "design.json").read_text())
    assert d["evaluation"]["methods"]["design"]["kmeans"] > 0.5
    m = json.loads((tmp_path / "projector" / "manifest.json").read_text())
    assert [x["part"] for x in m["captures"]] == d["names"]
    for x in m["captures"]:
        img = read_png(str(tmp_path / "projector" / x["file"]))
        assert img.shape == (1024, 1024) and img.dtype == np.uint16 and img.max() > 0
