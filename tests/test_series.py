"""Illumination series files: EXR round trip, resume after SIGKILL, bad input."""
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from catadioptric.simulator.files.exr import SeriesFileError, read_series, series_matrix, write_series
from clirun import run_cli, run_subprocess

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FAST = ["--res", "24", "--spp", "4", "--seed", "1", "--quiet"]


def cli(*args, **kw):
    """In this process (tests/clirun.py); in a fresh one where keywords are given."""
    return run_subprocess(*args, timeout=600, **kw) if kw else run_cli(*args)


def test_exr_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    imgs = rng.random((3, 5, 7)).astype(np.float32)
    labels = rng.integers(-1, 3, (5, 7))
    p = tmp_path / "s.exr"
    write_series(p, imgs, ["a", "b+", "b-"], labels=labels, metadata={"spp": 3})
    out, names, lab, meta = read_series(p)
    assert names == ["a", "b+", "b-"] and meta["spp"] == 3
    assert np.array_equal(out, imgs) and np.array_equal(lab, labels)
    G, y, _ = series_matrix(p)
    assert G.shape == (35, 3) and np.array_equal(G[:, 1], imgs[1].ravel())


def test_corrupt_and_truncated_files(tmp_path):
    p = tmp_path / "s.exr"
    write_series(p, np.ones((2, 4, 4), np.float32), ["a", "b"])
    data = p.read_bytes()
    (tmp_path / "trunc.exr").write_bytes(data[: len(data) // 2])
    (tmp_path / "junk.exr").write_bytes(b"not an exr at all")
    for name in ("trunc.exr", "junk.exr", "missing.exr"):
        with pytest.raises(SeriesFileError):
            read_series(tmp_path / name)
        r = cli("info", str(tmp_path / name))
        assert r.returncode != 0 and "Traceback" not in r.stderr and "error" in r.stderr


def test_render_info_and_load(tmp_path):
    out = tmp_path / "s.exr"
    r = cli("render", "--patterns", "basis:12", "--delta", "25", "--rung", "distant",
            "--out", str(out), *FAST)
    assert r.returncode == 0, r.stderr
    G, y, meta = series_matrix(out)
    assert G.shape == (24 * 24, 12) and y.shape == (24 * 24,)
    assert meta["seed"] == 1 and meta["spp"] == 4 and meta["rung"] == "distant"
    assert meta["device"]["focal_length_mm"] == 50.0 and "mitsuba" in meta["versions"]
    assert len(meta["pattern_list"]) == 12 and np.all(G >= 0) and G.max() > 0
    assert not os.path.exists(str(out) + ".parts")
    info = cli("info", str(out))
    assert info.returncode == 0 and "basis_011" in info.stdout and "label" in info.stdout


def test_signed_weights_file_becomes_pairs(tmp_path):
    w = np.zeros((2, 12))
    w[0, [1, 2]] = [1.0, 0.5]
    w[1, [3, 4]] = [2.0, -1.0]
    np.save(tmp_path / "w.npy", w)
    (tmp_path / "s.toml").write_text("[basis]\nm = 12\ndelta_deg = 25.0\n")
    out = tmp_path / "w.exr"
    r = cli("render", "--scene", str(tmp_path / "s.toml"), "--patterns", str(tmp_path / "w.npy"),
            "--out", str(out), *FAST)
    assert r.returncode == 0, r.stderr
    _, names, _, meta = read_series(out)
    assert names == ["w000", "w001+", "w001-"]
    rows = meta["patterns"]["rows"]
    assert rows[0]["kind"] == "single" and rows[0]["scale"] == 1.0
    assert rows[1]["kind"] == "pair" and rows[1]["scale_pos"] == 2.0
    assert rows[1]["scale_neg"] == 1.0
    # weights of any finite magnitude are scaled into the projector range: ×1e300 gives
    # the same (deterministic) image and records a 1e300 times larger scale
    np.save(tmp_path / "big.npy", w * 1e300)
    big = tmp_path / "big.exr"
    r = cli("render", "--scene", str(tmp_path / "s.toml"), "--patterns",
            str(tmp_path / "big.npy"), "--out", str(big), *FAST)
    assert r.returncode == 0, r.stderr
    images = read_series(out)[0]
    images_big, _, _, meta_big = read_series(big)
    assert np.isfinite(images_big).all()
    np.testing.assert_array_equal(images_big, images)
    assert meta_big["patterns"]["rows"][1]["scale_pos"] == pytest.approx(2e300)


def _kill_after_parts(args, out, parts_needed):
    """Start a render, SIGKILL it once ``parts_needed`` finished parts are on disk."""
    parts = str(out) + ".parts"
    proc = subprocess.Popen([sys.executable, "-m", "catadioptric.cli", *args, "--out", str(out)],
                            cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 300
    while time.time() < deadline and proc.poll() is None:
        if os.path.isdir(parts) and len([f for f in os.listdir(parts)
                                         if f.endswith(".npy")]) >= parts_needed:
            break
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    return len([f for f in os.listdir(parts) if f.endswith(".npy")])


# Resume after SIGKILL (and SIGINT, SIGTERM) mid-render and during the final write, for
# both methods, bit-identical to an uninterrupted run: tests/test_interrupts.py.


def test_camera_settings_are_not_part_of_the_resume_key(tmp_path):
    """The camera model is applied after rendering: a run killed with one camera setting
    resumes under a corrected one (not refused) and gives the corrected run's bytes."""
    args = ["render", "--patterns", "basis:30", "--delta", "20", "--rows-per-part", "4",
            "--res", "32", "--spp", "16", "--seed", "5", "--rung", "distant", "--quiet"]
    ref = tmp_path / "ref.exr"
    assert cli(*args, "--bit-depth", "10", "--out", str(ref)).returncode == 0
    out = tmp_path / "run.exr"
    done = _kill_after_parts([*args, "--bit-depth", "8"], out, 3)
    assert 3 <= done < 8 and not out.exists()
    r = cli(*args, "--bit-depth", "10", "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert out.read_bytes() == ref.read_bytes()


def test_same_command_same_bytes(tmp_path):
    """Two identical renders give byte-identical files (one pass and per pattern; the
    light tracer is the one exception, see catadioptric.simulator.rendering.render): one in this
    process, after whatever the suite rendered before (kernels cached in memory, other
    scenes loaded), one in a fresh interpreter."""
    for extra in (["--patterns", "basis:12", "--delta", "25", "--rung", "distant"],
                  ["--patterns", "uniform", "--method", "per-pattern", "--rung", "distant"],
                  ["--patterns", "basis:12", "--delta", "25"]):  # auto: the device
        a, b = tmp_path / "a.exr", tmp_path / "b.exr"
        for f, run in ((a, cli), (b, run_subprocess)):
            r = run("render", *extra, "--out", str(f), *FAST)
            assert r.returncode == 0, r.stderr
        assert a.read_bytes() == b.read_bytes(), extra


@pytest.mark.parametrize("extra, word", [
    (["--patterns", "basis:x"], "basis:N"),
    (["--patterns", "nope.npy"], "no such file"),
    (["--scene", "missing.toml"], "not found"),
    (["--out", "s.png"], ".exr"),
    (["--rung", "telescope"], "rung"),
    (["--delta", "-4"], "--delta"),
])
def test_bad_input(tmp_path, extra, word):
    args = ["render", "--out", str(tmp_path / "s.exr"), *FAST]
    r = cli(*args, *extra)
    assert r.returncode != 0 and word in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "s.exr").exists()


@pytest.mark.parametrize("toml, word", [
    ("[camera]\nresolutoin = 3\n", "resolutoin"),
    ("[camera]\nresolution = 2\n", "resolution"),
    ("[pcb]\nsize_mm = 1000\n", "size_mm"),
    ("[lights]\n", "lights"),
    ("[optics]\nmirror_alpha = 5.0\n", "mirror_alpha"),
    ("[optics]\nlens_colour = 1\n", "lens_colour"),
    ("[camera\n", "TOML"),
])
def test_bad_scene_config(tmp_path, toml, word):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(toml)
    r = cli("render", "--scene", str(cfg), "--out", str(tmp_path / "s.exr"), *FAST)
    assert r.returncode != 0 and word in r.stderr and "Traceback" not in r.stderr


def test_device_rungs_render(tmp_path):
    """The device rung from the camera side and the collimated rung by light tracing, through
    the same CLI and file format; the faceted lens cannot be rendered from the camera side."""
    for extra in (["--rung", "device", "--camera-side"], ["--rung", "collimated"]):
        out = tmp_path / f"{extra[1]}.exr"
        r = cli("render", "--patterns", "basis:12", "--delta", "25", "--out", str(out),
                "--res", "16", "--spp", "4", "--seed", "1", "--quiet", *extra)
        assert r.returncode == 0, r.stderr
        G, y, meta = series_matrix(out)
        assert meta["rung"] == extra[1] and meta["scene"]["optics"]["mirror_alpha"] == 0.2
        assert G.shape == (256, 12) and G.max() > 0 and np.all(G >= 0)
    cfg = tmp_path / "faceted.toml"
    cfg.write_text('[optics]\nlens = "faceted"\n')
    r = cli("render", "--scene", str(cfg), "--rung", "device", "--camera-side", "--out",
            str(tmp_path / "f.exr"), *FAST)
    assert r.returncode != 0 and "ideal lens" in r.stderr and "Traceback" not in r.stderr


def test_existing_output_kept_on_bad_input(tmp_path):
    out = tmp_path / "s.exr"
    out.write_bytes(b"previous result")
    r = cli("render", "--patterns", "nope.npy", "--out", str(out), *FAST)
    assert r.returncode != 0 and out.read_bytes() == b"previous result"


def test_channel_count_mismatch(tmp_path):
    w = np.ones((2, 7))
    np.save(tmp_path / "w.npy", w)
    r = cli("render", "--patterns", str(tmp_path / "w.npy"), "--out", str(tmp_path / "s.exr"),
            *FAST)
    assert r.returncode != 0 and "(k, m = 60)" in r.stderr


def test_export_opens_in_plain_mitsuba(tmp_path):
    """The exported XML loads with mi.load_file and renders what the in-memory scene renders."""
    from catadioptric.pipeline.settings import load_scene_config
    from catadioptric.pipeline.setup import build_setup
    from catadioptric.simulator.optics.patterns import uniform_pattern
    from catadioptric.simulator.rendering.render import Renderer
    from catadioptric.simulator.runtime import mi

    toml = tmp_path / "s.toml"
    toml.write_text("[camera]\nresolution = 24\n[pcb]\ntexture_res = 64\n")
    r = cli("export", "--scene", str(toml), "--out", str(tmp_path / "x"), "--quiet")
    assert r.returncode == 0, r.stderr
    assert sorted(os.listdir(tmp_path / "x" / "meshes")) == [
        "pcb_gold.ply", "pcb_silver.ply", "pcb_substrate.ply"]
    plain = mi.load_file(str(tmp_path / "x" / "scene.xml"))
    imgs = [np.array(mi.render(plain, spp=64, seed=s))[..., 0] for s in (1, 2)]
    scene = build_setup(load_scene_config(str(toml)), rung="distant").scene  # export's
    ours = Renderer(scene, spp=64, seed=3).render_one(uniform_pattern())
    noise = np.sqrt(np.mean((imgs[0] - imgs[1]) ** 2) / 2)  # per-pixel noise of one render
    # same scene: per-pixel difference consistent with the noise of two renders (×1.25, see
    # test_optical.py); the mean within 4 standard errors
    assert np.sqrt(np.mean((imgs[0] - ours) ** 2)) <= 1.25 * np.sqrt(2) * noise
    assert abs(imgs[0].mean() - ours.mean()) <= 4 * np.sqrt(2) * noise / np.sqrt(ours.size)


def test_camera_flags_quantise_the_series(tmp_path):
    out = tmp_path / "q.exr"
    r = cli("render", "--patterns", "uniform", "--exposure", "4", "--bit-depth", "8",
            "--out", str(out), *FAST)
    assert r.returncode == 0, r.stderr
    imgs, _, _, meta = read_series(out)
    codes = imgs * 4 * 255  # signal = radiance × exposure, on a 255-step scale
    assert np.allclose(codes, np.round(codes), atol=1e-3)
    assert meta["camera_model"]["bit_depth"] == 8 and meta["camera_model"]["exposure"] == 4.0
    r = cli("render", "--patterns", "uniform", "--bit-depth", "99", "--out", str(out), *FAST)
    assert r.returncode != 0 and "bit_depth" in r.stderr


def test_parts_folder_without_manifest_is_fresh(tmp_path):
    from catadioptric.simulator.files.series import ResumeMismatchError, SeriesParts
    folder = tmp_path / "x.exr.parts"
    folder.mkdir()  # a run that died between mkdir and the manifest
    parts = SeriesParts(str(folder), {"a": 1})
    assert not parts.done(0)
    SeriesParts(str(folder), {"a": 1})  # same job: reused
    with pytest.raises(ResumeMismatchError):
        SeriesParts(str(folder), {"a": 2})
