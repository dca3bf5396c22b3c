"""``import``: captured basis images in, a series out that the other commands read.

The oracle is a rendered series written out as a camera would have captured it: each
basis image as a 16-bit PNG at its own exposure (the image × exposure, quantised), plus a
constant dark offset, a dark frame and a label mask with a background value. Imported with
the manifest's exposures and the dark frame, the series is the rendered one again within
the quantisation (½ level of 65535 over the smallest exposure's scale), and ``fit`` on it
gives the accuracy ``fit`` gives on the rendered series (the same within one SE). The bad
inputs of the issue each end in one line naming the file."""
import csv
import json
import os

import numpy as np
import pytest

from clirun import run_cli
from catadioptric.simulator.files.exr import read_series
from catadioptric.simulator.files.images import write_png

M, DELTA, RES = 12, "25", 24
DARK = 800.0  # levels
PEAK = 50_000.0  # levels of the brightest pixel at exposure 1


@pytest.fixture(scope="module")
def captured(tmp_path_factory):
    """(folder, the rendered series' images and labels, its classes, per-image exposures)."""
    t = tmp_path_factory.mktemp("captured")
    r = run_cli("render", "--res", RES, "--spp", "16", "--patterns", f"basis:{M}", "--delta",
                DELTA, "--seed", "3", "--out", t / "basis.exr", "--quiet")
    assert r.returncode == 0, r.stderr
    images, names, labels, meta = read_series(str(t / "basis.exr"))
    scale = PEAK / images.max()
    exposures = np.linspace(0.5, 1.0, M)
    rows = []
    for k, img in enumerate(images):
        levels = np.round(img * scale * exposures[k] + DARK)
        write_png(str(t / f"cap_{k:02d}.png"), levels.astype(np.uint16))
        rows.append({"file": f"cap_{k:02d}.png", "cap": k, "exposure": exposures[k]})
    write_png(str(t / "dark.png"), np.full(images.shape[1:], DARK, np.uint16))
    mask = np.where(labels >= 0, labels, 255).astype(np.uint8)
    write_png(str(t / "mask.png"), mask)
    with open(t / "manifest.csv", "w", newline="") as f:
        w = csv.DictWriter(f, ["file", "cap", "exposure"])
        w.writeheader()
        w.writerows(reversed(rows))  # any order: sorted by cap
    classes = ",".join(f"{k}={c}" for k, c in enumerate(meta["classes"]))
    return t, images, labels, classes, exposures, scale


def _import(t, out, *extra, classes):
    return run_cli("import", "--manifest", t / "manifest.csv", "--labels", t / "mask.png",
                   "--classes", classes, "--background", "255", "--dark", t / "dark.png",
                   "--m", M, "--delta", DELTA, "--out", out, "--quiet", *extra)


def test_an_imported_capture_is_the_rendered_series_again(captured, tmp_path):
    t, images, labels, classes, exposures, scale = captured
    r = _import(t, tmp_path / "imported.exr", classes=classes)
    assert r.returncode == 0, r.stderr
    G, names, lab, meta = read_series(str(tmp_path / "imported.exr"))
    assert names == [f"basis_{j:03d}" for j in range(M)]
    # the import is relative to the first capture's exposure and the full scale
    want = images * scale * exposures[0] / 65535.0
    tol = 0.5 / 65535.0 * exposures[0] / exposures.min() + 1e-6
    assert np.abs(G - want).max() <= tol
    scored = labels >= 0
    assert np.array_equal(lab[scored], labels[scored]) and np.all(lab[~scored] == -2)
    assert meta["patterns"]["kind"] == "basis" and len(meta["patterns"]["basis"][
        "theta_deg"]) == M
    files = meta["captured"]["files"]
    assert [f["cap"] for f in files] == list(range(M)) and all(len(f["sha256"]) == 64
                                                               for f in files)
    assert meta["captured"]["corrections"]["dark"]["sha256"]


def test_fit_reads_an_imported_series_as_a_rendered_one(captured, tmp_path):
    t, *_, classes, _, _ = captured
    assert _import(t, tmp_path / "imported.exr", classes=classes).returncode == 0
    acc = {}
    for name, series in (("rendered", t / "basis.exr"), ("imported", tmp_path / "imported.exr")):
        r = run_cli("fit", "--series", series, "--method", "fda", "--out",
                    tmp_path / f"{name}.json", "--quiet")
        assert r.returncode == 0, r.stderr
        with open(tmp_path / f"{name}.json", encoding="utf-8") as f:
            acc[name] = json.load(f)["evaluation"]["accuracy"]["kmeans"]
    n = int((captured[2] >= 0).sum())
    se = (acc["rendered"] * (1 - acc["rendered"]) / n) ** 0.5  # binomial, one classifier
    assert abs(acc["rendered"] - acc["imported"]) <= max(se, 1 / n), acc


@pytest.mark.parametrize("case, word", [
    ("size", "cap_03.png"), ("missing", "caps"), ("mask", "mask"), ("table", "not in"),
    ("saturated", "saturated"), ("exposure", "exposure"), ("basis", "m = ")])
def test_bad_captures_end_in_one_line_and_write_nothing(captured, tmp_path, case, word):
    t, images, labels, classes, exposures, scale = captured
    import shutil
    u = tmp_path / "u"
    shutil.copytree(t, u)
    extra = []
    if case == "size":
        write_png(str(u / "cap_03.png"), np.zeros((RES, RES + 2), np.uint16))
    elif case == "missing":
        lines = (u / "manifest.csv").read_text().splitlines()
        (u / "manifest.csv").write_text("\n".join(l for l in lines if "cap_05" not in l))
    elif case == "mask":
        write_png(str(u / "mask.png"), np.zeros((RES + 1, RES), np.uint8))
    elif case == "table":
        classes = classes.rsplit(",", 1)[0]  # the last class left out of the table
    elif case == "saturated":
        write_png(str(u / "cap_00.png"), np.full((RES, RES), 65535, np.uint16))
    elif case == "exposure":
        text = (u / "manifest.csv").read_text().replace(f"cap_02.png,2,{exposures[2]}",
                                                        "cap_02.png,2,")
        (u / "manifest.csv").write_text(text)
    elif case == "basis":
        extra = ["--m", "15"]
    before = set(os.listdir(tmp_path))
    r = _import(u, tmp_path / "out.exr", *extra, classes=classes)
    lines = [x for x in r.stderr.strip().splitlines() if x.strip()]
    assert r.returncode == 2 and len(lines) == 1, r.stderr
    assert word in lines[0], lines[0]
    assert set(os.listdir(tmp_path)) == before


def test_a_bracket_of_exposures_merges_and_a_toml_manifest_gives_gains(captured, tmp_path):
    """Each cap captured twice: at exposure 1 and at exposure 4, where the bright pixels
    saturate (the long capture clipped at 65535), the odd caps at gain 2 and half those
    exposures, listed in a TOML manifest. The merge weights each level by min(v, 1 − v) and
    a saturated one by 0, so it is the truth within the short capture's quantisation
    (½ level; the long one's is a quarter of that); nothing is left saturated. The long
    captures alone are refused as saturated."""
    t, images, labels, classes, _, scale = captured
    lines = []
    for k, img in enumerate(images):
        gain = 2.0 if k % 2 else 1.0
        base = 1.0 / gain  # the odd caps at half the exposure: the same levels at gain 2
        for tag, exposure in (("s", base), ("l", 4.0 * base)):
            levels = np.minimum(np.round(img * scale * gain * exposure + DARK), 65535)
            write_png(str(tmp_path / f"{tag}{k:02d}.png"), levels.astype(np.uint16))
            lines.append(f'[[capture]]\nfile = "{tag}{k:02d}.png"\ncap = {k}\n'
                         f"exposure = {exposure}\ngain = {gain}\n")
    (tmp_path / "bracket.toml").write_text("\n".join(lines))
    common = ["--labels", t / "mask.png", "--classes", classes, "--background", "255",
              "--dark", t / "dark.png", "--m", M, "--delta", DELTA, "--quiet"]
    r = run_cli("import", "--manifest", tmp_path / "bracket.toml", *common, "--out",
                tmp_path / "hdr.exr")
    assert r.returncode == 0, r.stderr
    G, _, _, meta = read_series(str(tmp_path / "hdr.exr"))
    assert np.abs(G - images * scale / 65535.0).max() <= 0.5 / 65535.0 + 1e-6
    assert "hdr" in meta["captured"]["corrections"]
    assert meta["captured"]["corrections"]["saturated_pixels_unscored"] == 0
    assert len(meta["captured"]["files"]) == 2 * M
    long_only = "\n".join(x for x in lines if '"l' in x)
    (tmp_path / "long.toml").write_text(long_only)
    r = run_cli("import", "--manifest", tmp_path / "long.toml", *common, "--out",
                tmp_path / "long.exr")
    assert r.returncode == 2 and "saturated" in r.stderr, r.stderr
