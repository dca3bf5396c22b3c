"""Small traps a new user fell into: abbreviated flags, a broken pipe, info's pixel counts at
another resolution, and claim verdicts that call noise a refutation."""
import os
import re
import subprocess
import sys

import numpy as np

from clirun import ROOT, run_cli


def test_flags_are_not_abbreviated():
    """`render --m 30` is not `--method 30` (argparse's abbreviations are off): one line."""
    r = run_cli("render", "--m", "30", "--out", "/tmp/never.exr")
    assert r.returncode == 2 and "unrecognized arguments: --m" in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_a_broken_pipe_exits_quietly(tmp_path):
    """Output into a pipe whose reader has gone (`… | head`): no error line, no
    traceback, exit status 141 (128 + SIGPIPE, as a shell reports it)."""
    from catadioptric.simulator.files.exr import write_series
    f = tmp_path / "s.exr"
    write_series(f, np.zeros((2, 4, 4), np.float32), ["a", "b"],
                 metadata={"rung": "distant", "device": {}, "versions": {}})
    code = ("import os, sys\n"
            "r, w = os.pipe(); os.close(r); os.dup2(w, 1)\n"
            "from catadioptric.cli import main\n"
            f"sys.exit(main(['info', {str(f)!r}]))\n")
    p = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                       text=True, timeout=300)
    assert p.returncode == 141, (p.returncode, p.stderr)
    assert "Broken pipe" not in p.stderr and "Traceback" not in p.stderr, p.stderr


def test_info_counts_pixels_at_the_resolution_asked():
    """`info --scene F --res 24`: the pixel counts of a 24² render (they sum to 24²)."""
    scene = os.path.join(ROOT, "scenes", "suite", "two_paints.toml")
    r = run_cli("info", "--scene", scene, "--res", "24")
    assert r.returncode == 0, r.stderr
    m = re.search(r"pixels: (\d+) scored, (\d+) mixed, (\d+) background", r.stdout)
    assert m and sum(map(int, m.groups())) == 24 * 24, r.stdout


def test_a_claim_that_fails_by_less_than_the_noise_is_within_noise():
    """The paper's first claim (FDA with 4 images best): FDA 0.001 below another method
    over 1000 pixels (2 SE of the difference ≈ 0.018) is "within noise", not refuted; 0.1
    below is "does NOT hold"; above, "holds"."""
    from catadioptric.demo.studies import check_claims
    optical = {"fda_1": {"passed": True, "relative_rms": 0.01, "bound": 0.02}}
    for fda, verdict in ((0.90, "within noise"), (0.80, "does NOT hold"),
                         (0.95, "holds")):
        acc = {"fda": {"2": 0.85, "4": fda}, "pca": {"1": 0.70, "2": 0.75},
               "uniform": {"1": 0.901}}
        c1 = check_claims(acc, 1000, optical)[0]
        assert c1["verdict"] == verdict, (fda, c1)


def test_report_refuses_a_demo_made_with_other_settings(tmp_path):
    """`demo --res 16 … --out D` then `report --scene S --out D`: the report does not re-run
    the demo at the scene's own settings over the user's (it did, silently): one line
    naming what differs, nothing written; `report --out D` reports on that demo."""
    from test_scenes import _two_plates
    toml = _two_plates(tmp_path, res=32)
    out = tmp_path / "d"
    r = run_cli("demo", "--scene", toml, "--out", out, "--res", "16", "--spp", "8",
                "--series-spp", "32", "--optical-spp", "16", "--m", "12", "--delta", "25",
                "--rung", "distant", "--quiet")
    assert r.returncode == 0, r.stderr
    before = {p.name: p.stat().st_mtime_ns for p in out.iterdir()}
    r = run_cli("report", "--scene", toml, "--out", out, "--quiet")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "[camera] resolution 16 → 32" in r.stderr and "--rerun-demo" in r.stderr
    assert {p.name: p.stat().st_mtime_ns for p in out.iterdir()} == before


def test_the_readme_python_example_runs_as_written(capsys):
    """The README's Python example (scene file → series → FDA → patterns rendered through
    the scene's rung → optical scores), executed as it stands in the README, from the
    repository: one score image per discriminant, at the example's 32² px."""
    text = open(os.path.join(ROOT, "README.md"), encoding="utf-8").read()
    code = re.search(r"<!-- python:begin -->\s*```python\n(.*?)```", text, re.S).group(1)
    assert len(code.strip().splitlines()) <= 20
    cwd = os.getcwd()
    try:
        os.chdir(ROOT)
        env = {}
        exec(compile(code, "README.md", "exec"), env)
    finally:
        os.chdir(cwd)
    assert env["scores"].shape == (1, 32, 32)  # two paints: one discriminant
    assert np.isfinite(env["scores"]).all() and env["fda"].eigenvalues_[0] > 0
