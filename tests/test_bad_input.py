"""A corpus of bad input across every command. Each case asserts: a non-zero exit status, one
line on stderr naming the offending parameter or file, no traceback, an existing output
byte-identical, and nothing new left behind."""
import os
import shutil
import signal
import stat
import subprocess
import sys
import time
import warnings

import numpy as np
import pytest

from catadioptric.cli import main

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FAST = ["--res", "8", "--spp", "1", "--quiet"]


def _files(tmp):
    """weights, series and scene files the cases refer to."""
    np.save(tmp / "nan.npy", np.full((1, 60), np.nan))
    np.save(tmp / "zero.npy", np.zeros((1, 60)))
    np.save(tmp / "short.npy", np.ones((2, 7)))
    (tmp / "noweights.json").write_text('{"method": "fda"}')
    (tmp / "empty.txt").write_text("")
    (tmp / "binary.toml").write_bytes(bytes(range(256)))
    (tmp / "broken.toml").write_text("[camera\n")
    (tmp / "lights.toml").write_text("[lights]\n")
    (tmp / "typo.toml").write_text("[camera]\nresolutoin = 8\n")
    (tmp / "alpha.toml").write_text("[optics]\nmirror_alpha = 5.0\n[render]\nrung = \"device\"\n")
    (tmp / "devrung.toml").write_text("[render]\nrung = \"device\"\n")
    (tmp / "junk.exr").write_bytes(b"not an exr at all")
    (tmp / "afile").write_text("a regular file")
    (tmp / "previous.exr").write_bytes(b"previous result")
    (tmp / "previous.json").write_bytes(b"previous result")
    os.makedirs(tmp / "adir.exr", exist_ok=True)
    import trimesh
    trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]]).export(tmp / "tri.ply")
    (tmp / "oneclass.toml").write_text('[[object]]\nmesh = "tri.ply"\nlabel = "a"\n')
    (tmp / "sweep_obj.toml").write_text('[sweep]\nobjectives = ["joy"]\n[grid]\n'
                                        '"optics.mirror_alpha" = [0.1]\n')
    # a plain EXR without the catadioptric header, and a series with no channels listed
    import OpenEXR
    with OpenEXR.File({"type": OpenEXR.scanlineimage},
                      {"R": np.zeros((4, 4), np.float32)}) as f:
        f.write(str(tmp / "plain.exr"))
    from catadioptric.simulator.files.exr import write_series
    _no_channels(tmp / "nochan.exr")
    write_series(tmp / "uniform.exr", np.ones((1, 4, 4), np.float32), ["uniform"],
                 metadata={"patterns": {"kind": "uniform"}})
    write_series(tmp / "basis.exr", np.ones((3, 4, 4), np.float32), ["a", "b", "c"],
                 labels=np.zeros((4, 4)), metadata={"patterns": {"kind": "basis"}})
    _inspect_files(tmp)


def _inspect_files(tmp):
    """Weights files with and without a classifier or capture model, over a 3-cap basis
    (hand-written: inspect's and render's checks come before the classifier is applied,
    so no design has to run), basis series of that basis (ideal and noisy), and a scene
    file with the old [camera] read_noise key."""
    import json

    from catadioptric.simulator.files.exr import write_series
    from catadioptric.simulator.optics.geometry import DeviceGeometry
    from catadioptric.simulator.optics.patterns import BasisPatterns
    b3 = BasisPatterns.regular(DeviceGeometry(), m=3, delta_deg=10.0).to_dict()
    w3 = {"weights": [[1.0, 0.5, 0.0]], "names": ["w"], "basis": b3}
    (tmp / "unclassified.json").write_text(json.dumps(w3))
    (tmp / "classified.json").write_text(json.dumps(
        {**w3, "classes": ["a"], "classifier": {"features": 1, "labels": [0]}}))
    series = {"patterns": {"kind": "basis", "basis": b3}}
    write_series(tmp / "b3.exr", np.ones((3, 4, 4), np.float32), ["a", "b", "c"],
                 labels=np.zeros((4, 4)), metadata=series)
    b4 = BasisPatterns.regular(DeviceGeometry(), m=4, delta_deg=10.0).to_dict()
    write_series(tmp / "b4.exr", np.ones((4, 4, 4), np.float32), ["a", "b", "c", "d"],
                 labels=np.zeros((4, 4)), metadata={"patterns": {"kind": "basis", "basis": b4}})
    write_series(tmp / "other3.exr", np.ones((3, 4, 4), np.float32), ["a", "b", "c"],
                 labels=np.zeros((4, 4)), metadata={**series, "classes": ["z"]})
    write_series(tmp / "noisy3.exr", np.ones((3, 4, 4), np.float32), ["a", "b", "c"],
                 labels=np.zeros((4, 4)),
                 metadata={**series, "camera_model": {"full_well": 1000.0}})
    model = {"sensor": {"full_well_e": 1e4, "read_noise_e": 8.0, "adc_bits": 12},
             "projector": {"bits": 8, "gamma": 2.2}, "r_ref": 1.0, "budget_t_fw": 10.0,
             "captures": [{"name": "w", "exposure_t_fw": 10.0, "peak": 1.0, "frames": 11}]}
    (tmp / "modelled.json").write_text(json.dumps(
        {"weights": [[1.0] * 60], "names": ["w"], "capture_model": model}))
    (tmp / "wrongcaps.json").write_text(json.dumps(
        {"weights": [[1.0] * 60], "names": ["w"],
         "capture_model": {**model, "captures": [{**model["captures"][0], "name": "x"}]}}))
    (tmp / "badcomb.json").write_text(json.dumps(
        {"weights": [[1.0] * 60], "combination": [[1.0], [2.0]]}))
    (tmp / "oldnoise.toml").write_text("[camera]\nread_noise = 0.01\n")
    (tmp / "clash.json").write_text(json.dumps(
        {"weights": [[1.0, -1.0] * 30, [1.0] * 60], "names": ["a", "a+"]}))


def _no_channels(path):
    """A catadioptric series whose metadata lists no pattern channels (a label only)."""
    import OpenEXR
    with OpenEXR.File({"type": OpenEXR.scanlineimage, "catadioptric": '{"channels": []}'},
                      {"label": np.zeros((4, 4), np.float32)}) as f:
        f.write(str(path))


CASES = [
    # render: output paths
    (["render", "--out", "{t}/afile/x.exr"], "not a folder", "afile"),
    (["render", "--out", "{t}/adir.exr"], "existing folder", None),
    (["render", "--out", "{t}/s.png"], ".exr", None),
    # render: patterns
    (["render", "--patterns", "{t}/nope.npy", "--out", "{t}/previous.exr"], "no such file",
     "previous.exr"),
    (["render", "--patterns", "basis:x", "--out", "{t}/s.exr"], "basis:N", None),
    (["render", "--patterns", "{t}/nan.npy", "--out", "{t}/previous.exr"], "non-finite",
     "previous.exr"),
    (["render", "--patterns", "{t}/zero.npy", "--out", "{t}/s.exr"], "all zero", None),
    (["render", "--patterns", "{t}/short.npy", "--out", "{t}/s.exr"], "(k, m = 60)", None),
    (["render", "--patterns", "{t}/noweights.json", "--out", "{t}/s.exr"], "weights", None),
    (["render", "--patterns", "{t}/empty.txt", "--out", "{t}/s.exr"], "empty.txt", None),
    # render: scene files
    (["render", "--scene", "{t}/missing.toml", "--out", "{t}/s.exr"], "not found", None),
    (["render", "--scene", "{t}/binary.toml", "--out", "{t}/s.exr"], "binary.toml", None),
    (["render", "--scene", "{t}/broken.toml", "--out", "{t}/s.exr"], "TOML", None),
    (["render", "--scene", "{t}/lights.toml", "--out", "{t}/s.exr"], "lights", None),
    (["render", "--scene", "{t}/typo.toml", "--out", "{t}/s.exr"], "resolutoin", None),
    (["render", "--scene", "{t}/alpha.toml", "--out", "{t}/s.exr"], "mirror_alpha", None),
    # render: numbers
    (["render", "--res", "0", "--out", "{t}/s.exr"], "--res", None),
    (["render", "--spp", "-1", "--out", "{t}/s.exr"], "--spp", None),
    (["render", "--read-noise", "inf", "--out", "{t}/s.exr"], "--read-noise", None),
    (["render", "--hdr", "1,inf", "--out", "{t}/s.exr"], "hdr_exposures", None),
    (["render", "--hdr", "1,x", "--out", "{t}/s.exr"], "--hdr", None),
    (["render", "--full-well", "1e11", "--exposure", "1e6", "--out", "{t}/previous.exr"],
     "camera", "previous.exr"),
    (["render", "--full-well", "1e300", "--out", "{t}/s.exr"], "full_well", None),
    (["render", "--bit-depth", "99", "--out", "{t}/s.exr"], "bit_depth", None),
    (["render", "--projector-bits", "40", "--out", "{t}/s.exr"], "bits", None),
    (["render", "--projector-gamma", "0", "--out", "{t}/s.exr"], "--projector-gamma", None),
    (["render", "--rung", "telescope", "--out", "{t}/s.exr"], "--rung", None),
    (["render", "--rung", "distant", "--method", "light-tracer", "--out", "{t}/s.exr"], "light-tracer", None),
    (["render", "--delta", "0", "--out", "{t}/s.exr"], "--delta", None),
    (["render", "--res", "8192", "--out", "{t}/s.exr", "--quiet"], "too large", None),
    (["render", "--patterns", "basis:100000", "--out", "{t}/s.exr"], "too large", None),
    (["render", "--rung", "auto", "--rung-table", "{t}/nope.json", "--out", "{t}/s.exr"],
     "nope.json", None),
    # export-patterns
    (["export-patterns", "--patterns", "{t}/missing.json", "--out", "{t}/proj"],
     "missing.json", None),
    (["export-patterns", "--patterns", "{t}/short.npy", "--out", "{t}/proj"], "short.npy",
     None),
    (["export-patterns", "--patterns", "{t}/zero.npy", "--out", "{t}/proj"], "zero", None),
    (["export-patterns", "--patterns", "basis:4", "--bits", "12", "--out", "{t}/proj"],
     "--bits", None),
    (["export-patterns", "--patterns", "basis:4", "--resolution", "1", "--out", "{t}/proj"],
     "--resolution", None),
    (["export-patterns", "--patterns", "basis:4", "--resolution", "100000", "--out",
      "{t}/proj"], "--resolution", None),
    (["export-patterns", "--patterns", "basis:4", "--gamma", "1e300", "--out", "{t}/proj"],
     "--gamma", None),
    (["import", "{t}/nope", "--labels", "{t}/m.png", "--classes", "0=a", "--gamma", "nan",
      "--out", "{t}/i.exr"], "--gamma", None),
    (["compare", "--captured", "{t}/basis.exr", "--simulated", "{t}/basis.exr",
      "--tolerance", "5", "--out", "{t}/cmp"], "--tolerance", None),
    (["calibrate", "--captured", "{t}/basis.exr", "--scene", "{t}/devrung.toml", "--fit",
      "focus", "--out", "{t}/cal"], "--fit", None),
    (["calibrate", "--captured", "{t}/uniform.exr", "--scene", "{t}/devrung.toml",
      "--out", "{t}/cal"], "not a basis series", None),
    (["calibrate", "--captured", "{t}/basis.exr", "--out", "{t}/cal"], "--scene", None),
    (["calibrate", "--captured", "{t}/basis.exr", "--scene", "{t}/devrung.toml",
      "--out", "{t}/cal"], "caps other than", None),
    (["export-patterns", "--patterns", "basis:4", "--out", "{t}/previous.json"],
     "previous.json", "previous.json"),
    # info
    (["info", "{t}/junk.exr"], "junk.exr", None),
    (["info", "{t}/missing.exr"], "no such series file", None),
    (["info", "{t}/plain.exr"], "not a catadioptric series", None),
    (["info"], "series file", None),
    # export
    (["export", "--out", "{t}/afile"], "existing file", "afile"),
    (["export", "--scene", "{t}/devrung.toml", "--out", "{t}/x"], "distant", None),
    # demo and report
    (["demo", "--res", "0", "--out", "{t}/d"], "--res", None),
    (["demo", "--out", "{t}/afile"], "existing file", "afile"),
    (["demo", "--scene", "{t}/oneclass.toml", "--out", "{t}/d"], "two are needed", None),
    (["demo", "--m", "100000", "--out", "{t}/d", "--quiet"], "too large", None),
    (["report", "--out", "{t}/afile"], "existing file", "afile"),
    (["report", "--out", "{t}/r", "--compare", "{t}/nope"], "compare.json", None),
    # validate-geometry
    (["validate-geometry", "--hole-radius", "500", "--out", "{t}/g"], "hole_radius_mm", None),
    (["validate-geometry", "--alpha", "5", "--out", "{t}/g"], "mirror_alpha", None),
    # fit and score
    (["fit", "--series", "{t}/missing.exr", "--method", "fda", "--out", "{t}/w.json"],
     "missing.exr", None),
    (["fit", "--series", "{t}/uniform.exr", "--method", "pca", "--out", "{t}/previous.json"],
     "not a basis series", "previous.json"),
    (["fit", "--series", "{t}/basis.exr", "--method", "fda", "--out", "{t}/w.txt"], ".json",
     None),
    (["fit", "--series", "{t}/basis.exr", "--method", "fda", "--out", "{t}/w.json"],
     "two labelled classes", None),
    (["fit", "--series", "{t}/basis.exr", "--method", "magic", "--out", "{t}/w.json"],
     "--method", None),
    # design
    (["design", "--series", "{t}/missing.exr", "--captures", "2", "--out", "{t}/w.json"],
     "missing.exr", None),
    (["design", "--series", "{t}/uniform.exr", "--captures", "2", "--out",
      "{t}/previous.json"], "not a basis series", "previous.json"),
    (["design", "--series", "{t}/basis.exr", "--captures", "2", "--out", "{t}/w.json"],
     "two labelled classes", None),
    (["design", "--series", "{t}/basis.exr", "--captures", "0", "--out", "{t}/w.json"],
     "--captures", None),
    (["design", "--series", "{t}/basis.exr", "--captures", "3", "--signed", "--out",
      "{t}/w.json"], "even", None),
    (["design", "--series", "{t}/basis.exr", "--captures", "2", "--full-well", "0",
      "--out", "{t}/w.json"], "--full-well", None),
    (["design", "--series", "{t}/basis.exr", "--captures", "2", "--budget", "nan",
      "--out", "{t}/w.json"], "--budget", None),
    (["design", "--series", "{t}/basis.exr", "--captures", "2", "--out", "{t}/w.txt"],
     ".json", None),
    (["design", "--series", "{t}/basis.exr", "--captures", "2", "--scene",
      "{t}/devrung.toml", "--out", "{t}/w.json"], "ideal", None),
    (["design", "--series", "{t}/basis.exr", "--captures", "2", "--budget", "1e9", "--out",
      "{t}/w.json"], "fills the well", None),
    (["design", "--series", "{t}/basis.exr", "--captures", "2", "--adc-bits", "30", "--out",
      "{t}/w.json"], "adc_bits", None),
    (["design", "--series", "{t}/basis.exr", "--captures", "2", "--class-weight", "mood",
      "--out", "{t}/w.json"], "--class-weight", None),
    (["score", "--series", "{t}/basis.exr", "--out", "{t}/sc"], "weights", None),
    (["score", "--series", "{t}/nochan.exr", "--out", "{t}/sc"], "weights", None),
    # inspect
    (["inspect", "--weights", "{t}/noweights.json", "--series", "{t}/basis.exr", "--out",
      "{t}/ins"], "noweights.json", None),
    (["inspect", "--weights", "{t}/missing.json", "--series", "{t}/b3.exr", "--out",
      "{t}/ins"], "--weights", None),
    (["inspect", "--weights", "{t}/unclassified.json", "--series", "{t}/b3.exr", "--out",
      "{t}/ins"], "records no classifier", None),
    (["inspect", "--weights", "{t}/classified.json", "--captures", "{t}/uniform.exr",
      "--out", "{t}/ins"], "no label channel", None),
    (["inspect", "--weights", "{t}/classified.json", "--series", "{t}/missing.exr",
      "--out", "{t}/ins"], "missing.exr", None),
    (["inspect", "--weights", "{t}/classified.json", "--series", "{t}/basis.exr", "--out",
      "{t}/ins"], "no basis recorded", None),
    (["inspect", "--weights", "{t}/classified.json", "--captures", "{t}/b3.exr", "--out",
      "{t}/ins"], "not rendered from a weights file", None),
    (["inspect", "--weights", "{t}/classified.json", "--series", "{t}/noisy3.exr", "--out",
      "{t}/ins"], "noisy camera", None),
    (["inspect", "--weights", "{t}/classified.json", "--series", "{t}/b4.exr", "--out",
      "{t}/ins"], "another basis", None),
    (["inspect", "--weights", "{t}/classified.json", "--series", "{t}/other3.exr", "--out",
      "{t}/ins"], "not those the weights were made for", None),
    (["inspect", "--weights", "{t}/classified.json", "--series", "{t}/b3.exr", "--out",
      "{t}/afile"], "existing file", "afile"),
    # render: the capture model and read noise in e⁻
    (["render", "--budget", "10", "--out", "{t}/s.exr"], "no capture model", None),
    (["render", "--patterns", "{t}/wrongcaps.json", "--out", "{t}/s.exr"],
     "capture model's captures", None),
    (["render", "--patterns", "{t}/modelled.json", "--exposure", "2", "--out",
      "{t}/previous.exr"], "--exposure", "previous.exr"),
    (["render", "--patterns", "{t}/modelled.json", "--hdr", "1,2", "--out", "{t}/s.exr"],
     "--hdr", None),
    (["render", "--patterns", "{t}/badcomb.json", "--out", "{t}/s.exr"], "combination",
     None),
    (["render", "--patterns", "{t}/clash.json", "--out", "{t}/s.exr"], "uniquely named",
     None),
    (["render", "--patterns", "{t}/modelled.json", "--budget", "1e9", "--out", "{t}/s.exr"],
     "at most 10000", None),
    (["render", "--scene", "{t}/oldnoise.toml", "--out", "{t}/s.exr"], "read_noise_e", None),
    (["render", "--read-noise", "5", "--out", "{t}/s.exr"], "full well", None),
    # stability and sweep
    (["stability", "--bits", "0,8", "--out", "{t}/st"], "bits", None),
    (["stability", "--maps", "z", "--out", "{t}/st"], "maps", None),
    (["stability", "--full-well", "-3", "--out", "{t}/st"], "full_well", None),
    (["stability", "--fda-shrinkage", "1.5", "--out", "{t}/st"], "fda-shrinkage", None),
    (["sweep", "--config", "{t}/missing.toml", "--out", "{t}/sw"], "missing.toml", None),
    (["sweep", "--config", "{t}/sweep_obj.toml", "--out", "{t}/sw"], "joy", None),
]


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    t = tmp_path_factory.mktemp("corpus")
    _files(t)
    return t


def test_the_corpus_is_large_enough():
    assert len(CASES) >= 40 and len({c[0][0] for c in CASES}) >= 9


@pytest.mark.parametrize("args, word, kept", CASES, ids=[" ".join(c[0][:3]) for c in CASES])
def test_bad_input(corpus, capsys, args, word, kept):
    t = str(corpus)
    argv = [a.format(t=t) for a in args]
    before = {p: (open(os.path.join(t, p), "rb").read() if os.path.isfile(os.path.join(t, p))
                  else None) for p in os.listdir(t)}
    with warnings.catch_warnings(record=True) as caught:  # would reach a user's stderr
        warnings.simplefilter("always")
        try:
            code = main(argv + (["--quiet"] if argv[0] in ("render", "demo") and "--quiet"
                                not in argv else []))
        except SystemExit as e:  # argparse
            code = e.code
    err = capsys.readouterr().err
    assert not [str(w.message) for w in caught], [str(w.message) for w in caught]
    lines = [x for x in err.strip().splitlines() if x.strip()]
    assert code not in (0, None), (argv, err)
    assert "Traceback" not in err, err
    assert len(lines) == 1, err
    assert word in lines[0], (word, lines[0])
    after = {p: (open(os.path.join(t, p), "rb").read() if os.path.isfile(os.path.join(t, p))
                 else None) for p in os.listdir(t)}
    assert set(after) == set(before), set(after) ^ set(before)  # nothing new left behind
    if kept:
        assert after[kept] == before[kept]  # an existing output is untouched


def _closed_to_others(path):
    """The first folder on the way to ``path`` that other users cannot enter, else None."""
    p = os.path.abspath(path)
    while True:
        if not os.stat(p).st_mode & stat.S_IXOTH:
            return p
        parent = os.path.dirname(p)
        if parent == p:
            return None
        p = parent


def test_unwritable_output_folder(tmp_path):
    """As a normal user (nobody), a folder one cannot write to is refused up front."""
    if os.geteuid() != 0 or shutil.which("setpriv") is None:
        pytest.skip("needs root and setpriv to run as another user")
    blocked = _closed_to_others(ROOT)
    if blocked:  # e.g. a clone inside `mktemp -d` (mode 0700): nobody cannot import it
        pytest.skip(f"{blocked} is closed to other users, so 'nobody' cannot run the project")
    locked = tmp_path / "locked"
    locked.mkdir()
    os.chmod(locked, 0o755)
    home = tmp_path / "home"
    home.mkdir()
    os.chmod(home, 0o777)
    os.chmod(tmp_path, 0o755)
    env = {**os.environ, "HOME": str(home), "DRJIT_CACHE_DIR": str(home / "drjit")}
    r = subprocess.run(["setpriv", "--reuid=65534", "--regid=65534", "--clear-groups",
                        sys.executable, "-m", "catadioptric.cli", "render", "--out",
                        str(locked / "s.exr"), *FAST], cwd=ROOT, capture_output=True,
                       text=True, timeout=300, env=env)
    assert r.returncode == 2 and "not writable" in r.stderr and "Traceback" not in r.stderr
    assert os.listdir(locked) == []


def test_interrupt_during_a_render(tmp_path):
    """Ctrl-C (SIGINT) mid-render: exit 130, one line, no traceback (Dr.Jit wraps the
    KeyboardInterrupt in a RuntimeError); the finished parts stay for the resume."""
    out = tmp_path / "s.exr"
    proc = subprocess.Popen([sys.executable, "-m", "catadioptric.cli", "render", "--patterns",
                             "basis:30", "--delta", "20", "--method", "per-pattern", "--res",
                             "48", "--spp", "16", "--out", str(out), "--quiet"], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    parts = str(out) + ".parts"
    deadline = time.time() + 300
    while time.time() < deadline and proc.poll() is None:
        if os.path.isdir(parts) and any(f.endswith(".npy") for f in os.listdir(parts)):
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1 and "resume" in err
    assert not out.exists() and os.path.isdir(parts)


def test_info_on_a_series_without_channels(tmp_path):
    _no_channels(tmp_path / "n.exr")
    r = subprocess.run([sys.executable, "-m", "catadioptric.cli", "info", str(tmp_path / "n.exr")],
                       cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and "no pattern channels" in r.stdout, r.stderr


def test_a_bug_shows_its_traceback(monkeypatch, capsys):
    """Unexpected exceptions are not disguised as input errors."""
    import catadioptric.render.render_cmd as sc
    monkeypatch.setattr(sc, "cmd_info", lambda args: 1 / 0)
    assert main(["info", "x.exr"]) == 1
    err = capsys.readouterr().err
    assert "Traceback" in err and "ZeroDivisionError" in err and "bug" in err



HEAVY = ("mitsuba", "drjit", "sklearn", "matplotlib", "ray", "trimesh")
PROBE = """
import sys
from catadioptric.cli import main
try:
    rc = main(sys.argv[1:])
except SystemExit as e:
    rc = e.code
print("RC", rc, "LOADED", *[m for m in {heavy!r} if m in sys.modules])
"""


@pytest.mark.parametrize("command", [["render", "--out", "{t}/x.exr"], ["demo", "--out", "{t}/d"],
                                     ["stability", "--out", "{t}/s"], ["info"],
                                     ["report", "--out", "{t}/r"], ["export", "--out", "{t}/e"],
                                     ["validate-geometry", "--out", "{t}/v"]])
def test_a_scene_file_error_comes_before_the_renderer_loads(tmp_path, command):
    """A misspelt key is reported in one line before Mitsuba, Dr.Jit, scikit-learn,
    matplotlib, Ray or trimesh are imported — what makes the error quick (≈ 1 s measured on
    the 2-core Xeon, against 4–6 s with the renderer loaded; the time itself is not
    asserted: wall-clock bounds fail under load)."""
    bad = tmp_path / "bad.toml"
    bad.write_text("[render]\nspp_typo = 3\n")
    args = [a.replace("{t}", str(tmp_path)) for a in command] + ["--scene", str(bad)]
    r = subprocess.run([sys.executable, "-c", PROBE.format(heavy=HEAVY), *args], cwd=str(tmp_path),
                       capture_output=True, text=True, timeout=300)
    assert "spp_typo" in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    last = r.stdout.strip().splitlines()[-1].split()
    assert last[:2] == ["RC", "2"] and last[2:] == ["LOADED"], r.stdout
