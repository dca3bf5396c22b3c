"""Objects of one's own: scene files with meshes, materials and labels; the material
library; Gerber boards; ground truth from what the camera sees."""
import json
import math
import os

import numpy as np
import pytest
import trimesh

from catadioptric.pipeline.settings import ConfigError, load_scene_config
from catadioptric.pipeline.setup import build_setup, check_classes
from catadioptric.scenes import gerber, materials
from catadioptric.scenes.pcb import PCB, PCBParams
from catadioptric.simulator.runtime import mi
from clirun import run_cli

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def cli(*args):
    return run_cli(*args)  # in this process (tests/clirun.py)


def _plate(path, x0, y0, x1, y1, z=0.0):
    m = trimesh.Trimesh([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]],
                        [[0, 1, 2], [0, 2, 3]], process=False)
    m.export(path)
    return path


def _two_plates(tmp_path, extra_a="", extra_b="", res=32):
    _plate(tmp_path / "a.ply", -8, -8, 0, 8)
    _plate(tmp_path / "b.stl", 0, -8, 8, 8)
    toml = tmp_path / "s.toml"
    toml.write_text(f"""
[camera]
resolution = {res}
[[object]]
mesh = "a.ply"
material = "paint_matte"
label = "left"
{extra_a}
[[object]]
mesh = "b.stl"
material = "ceramic"
label = "right"
{extra_b}
""")
    return toml


def test_every_library_material_loads_with_and_without_variation():
    for name, m in materials.LIBRARY.items():
        assert m.source and m.description
        mi.load_dict(materials.bsdf(name, albedo_rel_std=0, alpha_log_std=0))
        mi.load_dict(materials.bsdf(name, res=16))
    with pytest.raises(ValueError, match="unknown material"):
        materials.lookup("unobtainium")
    with pytest.raises(ValueError, match="type"):
        materials.lookup({"type": "fur"})


def test_variation_has_the_requested_spread():
    d = materials.bsdf("paint_matte", albedo=0.4, albedo_rel_std=0.1, alpha_log_std=0.0,
                       res=256, seed=3)
    albedo = np.array(d["diffuse_reflectance"]["bitmap"])
    assert albedo.mean() == pytest.approx(0.4, rel=0.02)
    assert albedo.std() / albedo.mean() == pytest.approx(0.1, rel=0.05)
    c = materials.bsdf("copper", alpha_log_std=0.3, res=256, seed=3)
    a = np.log(np.array(c["alpha"]["bitmap"]))
    assert a.std() == pytest.approx(0.3, rel=0.05)


def test_mesh_scene_labels_from_what_the_camera_sees(tmp_path):
    """Two plates split the field at x = 0: each class covers its half (up to the mixed
    column at the seam), the rest of the field (|x| or |y| > 8 mm) is background."""
    cfg = load_scene_config(str(_two_plates(tmp_path)))
    setup = build_setup(cfg, rung="distant")
    assert setup.classes == ("left", "right")
    lab = setup.labels
    n = setup.resolution
    pts = setup.scene.pixel_points(1)[:, :, 0, :]
    half = 0.5 * 18.0 / n  # half a pixel [mm]
    inside = (np.abs(pts[..., 1]) < 8 - half) & (np.abs(pts[..., 0]) < 8 - half)
    left = inside & (pts[..., 0] < -half)
    right = inside & (pts[..., 0] > half)
    assert np.all(lab[left] == 0) and np.all(lab[right] == 1)
    outside = (np.abs(pts[..., 1]) > 8 + half) | (np.abs(pts[..., 0]) > 8 + half)
    assert np.all(lab[outside] == -2)
    check_classes(setup)


def test_units_and_transforms(tmp_path):
    _plate(tmp_path / "cm.ply", 0, 0, 1, 1)  # 1 cm square
    toml = tmp_path / "t.toml"
    toml.write_text('[[object]]\nmesh = "cm.ply"\nunits = "cm"\nlabel = "a"\n'
                    'transform = { rotate_deg = [0, 0, 90], translate_mm = [5, 0, 0] }\n'
                    '[[object]]\nmesh = "cm.ply"\nlabel = "b"\nname = "second"\n')
    from catadioptric.scenes import build_object
    obj = build_object(load_scene_config(str(toml)).object)
    np.testing.assert_allclose(obj.meshes[0].bounds, [[-5, 0, 0], [5, 10, 0]], atol=1e-9)
    np.testing.assert_allclose(obj.meshes[1].bounds, [[0, 0, 0], [1, 1, 0]], atol=1e-9)


@pytest.mark.parametrize("body, word", [
    ('[[object]]\nmesh = "missing.ply"\nlabel = "a"\n', "missing.ply"),
    ('[[object]]\nmesh = "a.ply"\nmaterial = "unobtainium"\nlabel = "a"\n'
     '[[object]]\nmesh = "a.ply"\nlabel = "b"\nname = "x"\n', "unobtainium"),
    ('[[object]]\nmesh = "a.ply"\nmaterial = { type = "fur" }\nlabel = "a"\n', "type"),
    ('[[object]]\nmesh = "a.ply"\nlabel = "a"\n', "two are needed"),
    ('[[object]]\nmesh = "a.ply"\nlabel = "a"\ncolour = 1\n', "colour"),
    ('[[object]]\nmesh = "a.ply"\nunits = "furlong"\nlabel = "a"\n', "units"),
    ('[[object]]\nmesh = "a.ply"\nlabel = "a"\ntransform = { scale = -1 }\n', "scale"),
    ('[pcb]\nlayout_seed = 1\n[[object]]\nmesh = "a.ply"\n', "one object"),
])
def test_bad_object_sections(tmp_path, body, word):
    _plate(tmp_path / "a.ply", -1, -1, 1, 1)
    toml = tmp_path / "bad.toml"
    toml.write_text(body)
    with pytest.raises(ConfigError, match=word):
        load_scene_config(str(toml))
    r = cli("render", "--scene", str(toml), "--out", str(tmp_path / "x.exr"), "--res", "8",
            "--quiet")
    assert r.returncode == 2 and word in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "x.exr").exists()


def test_mesh_without_faces_and_object_outside_the_field(tmp_path):
    trimesh.PointCloud([[0, 0, 0], [1, 1, 0]]).export(tmp_path / "points.ply")
    _plate(tmp_path / "a.ply", -1, -1, 1, 1)
    _plate(tmp_path / "far.ply", 50, 50, 52, 52)
    toml = tmp_path / "s.toml"
    toml.write_text('[[object]]\nmesh = "points.ply"\nlabel = "a"\n'
                    '[[object]]\nmesh = "a.ply"\nlabel = "b"\n')
    r = cli("render", "--scene", str(toml), "--out", str(tmp_path / "x.exr"), "--quiet")
    assert r.returncode == 2 and "no faces" in r.stderr and "points.ply" in r.stderr
    toml.write_text('[[object]]\nmesh = "far.ply"\nlabel = "far"\n'
                    '[[object]]\nmesh = "a.ply"\nlabel = "near"\n')
    r = cli("demo", "--scene", str(toml), "--out", str(tmp_path / "d"), "--res", "8",
            "--quiet")
    assert r.returncode == 2 and "far" in r.stderr and "field of view" in r.stderr
    assert not (tmp_path / "d" / "summary.json").exists()
    # every command that reads the scene refuses it before rendering, naming the object
    # and the field's extent
    for args in (["info"], ["render", "--out", str(tmp_path / "x.exr"), "--quiet"]):
        r = cli(*args, "--scene", str(toml))
        assert r.returncode == 2, (args, r.stderr)
        assert "'object_0' (far.ply, label 'far') not seen" in r.stderr, r.stderr
        assert "[-9, 9] mm" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "x.exr").exists()


def test_ray_traced_labels_match_the_layout():
    """The PCB's labels two ways: from its 2-D layout (exact, analytic) and from the camera
    rays hitting its meshes; they differ only where the meshes approximate the layout (disks
    as 48-gons): ≤ 0.2 % of the pixels."""
    from catadioptric.simulator.optics.geometry import DeviceGeometry
    from catadioptric.simulator.optics.patterns import BasisPatterns
    from catadioptric.simulator.rendering.scene import DistantScene
    pcb = PCB(PCBParams(texture_res=32))
    scene = DistantScene(pcb.mitsuba_shapes(), BasisPatterns.regular(DeviceGeometry(), m=4),
                         resolution=96, max_depth=2)
    a = pcb.pixel_labels(scene.pixel_points(4))
    b = scene.pixel_labels(pcb.shape_labels(), 4)
    assert np.mean(a == b) > 0.998


def test_gerber_round_trip(tmp_path):
    """The built-in board written out as Gerber (gerbonara) reads back to the same labels:
    every pixel that is pure in both has the same class."""
    from catadioptric.scenes import build_object, normalise_object
    from catadioptric.simulator.optics.geometry import DeviceGeometry
    from catadioptric.simulator.optics.patterns import BasisPatterns
    from catadioptric.simulator.rendering.scene import DistantScene
    pcb = PCB(PCBParams(texture_res=32))
    paths = gerber.write_pcb(pcb, str(tmp_path))
    board = build_object(normalise_object("gerber", gerber.scene_table(paths, pcb),
                                          base=str(tmp_path)))
    assert board.classes == ("substrate", "silver", "gold")
    basis = BasisPatterns.regular(DeviceGeometry(), m=4)
    la = DistantScene(pcb.mitsuba_shapes(), basis, resolution=96, max_depth=2).pixel_labels(
        pcb.shape_labels())
    lb = DistantScene(board.mitsuba_shapes(), basis, resolution=96, max_depth=2).pixel_labels(
        board.shape_labels())
    both = (la >= 0) & (lb >= 0)
    assert both.sum() > 0.8 * (la >= 0).sum()
    assert np.array_equal(la[both], lb[both])
    # areas read back against the layout's own ground truth (Monte Carlo over the board:
    # SE = A·√(p(1 − p)/n) ≈ 0.3 mm² for n = 2·10⁵; allow 4 SE)
    d = board.describe()["regions_mm2"]
    rng = np.random.default_rng(0)
    n = 200_000
    xy = rng.uniform(-10, 10, (n, 2))
    lab = pcb.material_at(xy[:, 0], xy[:, 1])
    for region, k in (("finish", 2), ("copper", 1)):
        p = np.mean(lab == k)
        se = 400 * math.sqrt(p * (1 - p) / n)
        assert abs(d[region] - 400 * p) < 4 * se + 0.05, (region, d[region], 400 * p, se)


def test_gerber_clear_polarity_makes_holes(tmp_path):
    from gerbonara import MM, GerberFile
    from gerbonara.graphic_objects import Region
    g = GerberFile()
    g.objects += [Region([(0, 0), (10, 0), (10, 10), (0, 10)], unit=MM),
                  Region([(2, 2), (4, 2), (4, 4), (2, 4)], unit=MM, polarity_dark=False)]
    path = tmp_path / "c.gbr"
    g.save(str(path))
    gerber._fix_gerbonara_output(str(path))
    geom = gerber.read_layer(str(path))
    assert geom.area == pytest.approx(96.0, rel=1e-6)
    assert len(geom.interiors) == 1
    (tmp_path / "junk.gbr").write_text("this is not gerber")
    from catadioptric.scenes import build_object, normalise_object
    with pytest.raises(ValueError, match="junk.gbr"):
        build_object(normalise_object("gerber", {"copper": "junk.gbr", "mask": "c.gbr"},
                                      base=str(tmp_path)))


def test_the_readme_scene_file_works(tmp_path):
    """The documentation's mesh + labels example (docs/scenes.md, after its
    ``<!-- scene:mesh -->`` marker), verbatim, with two plates as its meshes: it loads, both
    classes are seen by the camera, and it renders and runs through `demo`."""
    page = open(os.path.join(ROOT, "docs", "scenes.md"), encoding="utf-8").read()
    toml = page.split("<!-- scene:mesh -->", 1)[1].split("```toml\n", 1)[1].split("```", 1)[0]
    assert 'mesh = "left.ply"' in toml and 'mesh = "right.stl"' in toml
    _plate(tmp_path / "left.ply", -7, -6, -1, 6)
    _plate(tmp_path / "right.stl", 1, -6, 7, 6)
    (tmp_path / "my.toml").write_text(toml)
    r = cli("info", "--scene", str(tmp_path / "my.toml"))
    assert r.returncode == 0, r.stderr
    assert "matte" in r.stdout and "metal" in r.stdout
    out = tmp_path / "d"
    r = cli("demo", "--scene", str(tmp_path / "my.toml"), "--out", str(out), "--res", "16",
            "--spp", "8", "--series-spp", "64", "--m", "12", "--delta", "25", "--rung", "distant",
            "--quiet")
    assert r.returncode == 0, r.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["classes"] == ["matte", "metal"] and s["pixels"]["per_class"]["metal"] > 0


def test_info_shows_scene_and_basis(tmp_path):
    """info --scene leads with the objects (mesh, material, label, pixels seen) and the
    device; the cap table comes with --caps; the basis is named once."""
    r = cli("info", "--scene", str(_two_plates(tmp_path)))
    assert r.returncode == 0, r.stderr
    out = r.stdout
    assert out.index("objects") < out.index("device:") and "θ [deg]" not in out
    rows = {line.split()[0]: line.split() for line in out.splitlines()
            if line.startswith("object_")}
    assert rows["object_0"][1:4] == ["a.ply", "paint_matte", "left"]
    assert rows["object_1"][1:4] == ["b.stl", "ceramic", "right"]
    # each plate is half of the 32² px field: ≈ 512 pixels seen
    assert all(400 < float(v[4]) < 520 for v in rows.values()), rows
    assert out.count("m = 60 caps") == 1
    r = cli("info", "--scene", str(_two_plates(tmp_path)), "--caps")
    assert r.returncode == 0 and "θ [deg]" in r.stdout and len(r.stdout.splitlines()) > 60


def test_fit_and_score_round_trip(tmp_path):
    """fit writes weights that render takes, and says how well they separate the classes
    (cross-validated k-means and linear classifier, recall per class, the class on each
    side of each ± pattern); score turns the rendered ± pairs into score images that equal
    G·w of the series within noise (two renders of each), with the same account."""
    toml = _two_plates(tmp_path, res=16)
    series = tmp_path / "s.exr"
    common = ["--scene", str(toml), "--res", "16", "--delta", "25", "--rung", "distant", "--quiet"]
    r = cli("render", "--patterns", "basis:12", "--spp", "64", "--seed", "1",
            "--out", str(series), *common)
    assert r.returncode == 0, r.stderr
    w = tmp_path / "w.json"
    r = cli("fit", "--series", str(series), "--method", "fda", "--out", str(w))
    assert r.returncode == 0, r.stderr
    assert "recall left" in r.stderr and "fda_1: + side" in r.stderr
    fit = json.loads(w.read_text())
    assert fit["components"] == 1 and len(fit["weights"][0]) == 12
    ev = fit["evaluation"]
    assert set(ev["accuracy"]) == {"kmeans", "linear"}
    assert set(ev["recall"]["linear"]) == {"left", "right"}
    # two paints that differ in colour: the one FDA score separates them
    assert ev["accuracy"]["linear"] > 0.9 and ev["accuracy"]["kmeans"] > 0.9, ev
    from catadioptric.simulator.files.exr import series_matrix
    G, y, _ = series_matrix(series)
    # the sides against an oracle: the class means of G·w computed here
    gw = G @ np.array(fit["weights"][0])
    means = {c: gw[y == k].mean() for k, c in enumerate(["left", "right"])}
    side = ev["sides"][0]
    assert means[side["positive"]] > means[side["negative"]]
    assert side["class_means"]["left"] == pytest.approx(means["left"], rel=1e-4)
    scores = []
    for seed in ("2", "3"):
        pat = tmp_path / f"p{seed}.exr"
        r = cli("render", "--patterns", str(w), "--spp", "64", "--seed", seed,
                "--out", str(pat), *common)
        assert r.returncode == 0, r.stderr
        out = tmp_path / f"scores{seed}"
        r = cli("score", "--series", str(pat), "--out", str(out), "--quiet")
        assert r.returncode == 0, r.stderr
        assert (out / "fda_1.png").stat().st_size > 1000
        # the unscored pixels (background and mixed: ≈ 1/3 of this field) are masked, drawn
        # in the mask's grey, which the score's colour map (viridis) never takes
        import matplotlib.image
        png = matplotlib.image.imread(str(out / "fda_1.png"))[..., :3]
        grey = np.all(np.abs(png - 191 / 255) < 1.5 / 255, axis=-1)
        assert grey.mean() > 0.05, grey.mean()
        sj = json.loads((out / "scores.json").read_text())
        assert sj["sides"][0]["positive"] == side["positive"], sj
        # the recorded classifiers (fitted by fit on the series, not refitted here)
        assert sj["accuracy"]["linear"]["value"] > 0.9, sj
        assert sj["accuracy"]["kmeans"]["value"] > 0.9, sj
        from catadioptric.simulator.files.exr import read_series
        img, names, _, _ = read_series(out / "scores.exr")
        assert names == ["fda_1"]
        scores.append(img[0])
    dig = (G @ np.array(fit["weights"][0])).reshape(16, 16)
    opt = 0.5 * (scores[0] + scores[1])
    m = (y >= 0).reshape(16, 16)
    noise = math.sqrt(np.mean((scores[0] - scores[1])[m] ** 2) / 4)
    assert np.sqrt(np.mean((opt - dig)[m] ** 2)) < 4 * noise + 0.05 * dig[m].std()
    assert np.corrcoef(opt[m], dig[m])[0, 1] > 0.95


def test_demo_and_report_on_two_classes(tmp_path):
    """Any number of classes c ≥ 2: FDA has c − 1 = 1 discriminant, k-means k = 2."""
    toml = _two_plates(tmp_path, res=16)
    out = tmp_path / "d"
    r = cli("demo", "--scene", str(toml), "--out", str(out), "--res", "16", "--spp", "8",
            "--series-spp", "64", "--m", "12", "--delta", "25", "--rung", "distant", "--quiet")
    assert r.returncode == 0, r.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["classes"] == ["left", "right"] and list(s["optical_vs_digital"])[:1] == ["fda_1"]
    assert len(s["accuracy"]["fda"]) == 1
    r = cli("report", "--out", str(out), "--fs-max", "2", "--pca-max", "2", "--nmf-max", "1",
            "--quiet")
    assert r.returncode == 0, r.stderr
    s = json.loads((out / "summary.json").read_text())
    assert "cross_object" in s and s["cross_object"]["object"]["kind"] == "meshes"


def test_suite_scene_files_load():
    """Every suite scene loads and says what it tests."""
    folder = os.path.join(ROOT, "scenes", "suite")
    names = sorted(f for f in os.listdir(folder) if f.endswith(".toml"))
    assert names == ["brushed_aluminium.toml", "gerber_board.toml", "pcb.toml",
                     "scratched_part.toml", "two_paints.toml"]
    for n in names:
        cfg = load_scene_config(os.path.join(folder, n))
        assert "Tests:" in cfg.description, n
        setup = build_setup(cfg, rung="distant")
        check_classes(setup)
