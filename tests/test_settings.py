"""One settings model: the scene file's ``[render]`` sample counts reach every command that
renders (``render``, ``demo`` and the ``report`` that reuses it, ``stability``), a flag
overrides them, and the metadata says which; ``scenes/pcb.toml`` is the defaults."""
import json
import os

import pytest
import tomllib

from catadioptric.pipeline.settings import DEFAULTS, ConfigError, load_scene_config
from catadioptric.pipeline.series import RENDER_KEYS, DemoSettings
from clirun import run_cli

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def cli(*args):
    return run_cli(*args)  # in this process (tests/clirun.py)


def test_the_shipped_default_scene_is_the_defaults():
    """Every default of every section is in scenes/pcb.toml with the same value (None: no
    TOML value, left out; the lens's radius and focal length as comments, because setting
    them stops sweeps from scaling the lens with the mirror), and loading the file gives the
    same configuration as none."""
    path = os.path.join(ROOT, "scenes", "pcb.toml")
    with open(path, "rb") as f:
        raw = tomllib.load(f)
    with open(path, encoding="utf-8") as f:
        text = f.read()
    commented = {"lens_radius_mm", "lens_focal_length_mm"}
    for section, values in DEFAULTS.items():
        assert set(raw.get(section, {})) <= set(values), section
        for key, v in values.items():
            if key in commented:
                assert key not in raw[section] and f"# {key} = {v!r}" in text, key
            elif v is not None:
                assert raw.get(section, {}).get(key) == v, (section, key, v)
    a = load_scene_config(path).to_dict()
    b = load_scene_config(None).to_dict()
    for k in DEFAULTS:
        assert a[k] == b[k], k
    # the lens keys left unset are what lets a sweep over f scale the lens
    assert not load_scene_config(path).given("optics") & commented


def test_settings_come_from_the_file_then_flags(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text("[render]\nspp = 8\noptical_spp = 12\n")
    cfg = load_scene_config(str(p))
    s = DemoSettings.from_scene(cfg, series_spp=32, spp=None)
    assert (s.spp, s.optical_spp, s.series_spp) == (8, 12, 32)
    assert s.emitter_samples == DEFAULTS["render"]["emitter_samples"]
    src = DemoSettings.sources(cfg, series_spp=32, spp=None)
    assert src == {"spp": "scene file", "optical_spp": "scene file", "series_spp": "flag",
                   "emitter_samples": "default", "optical_emitter_samples": "default",
                   "mirror_scatters": "default", "object_interreflection": "default",
                   "walk_filter_px": "default"}
    assert set(src) == set(RENDER_KEYS)
    # the dataclass's own defaults are the scene file's defaults
    assert DemoSettings() == DemoSettings.from_scene(load_scene_config(None))


def test_render_counts_in_the_file_reach_demo_report_stability_and_render(tmp_path):
    """End to end, read back from what each command's renderers recorded."""
    scene = tmp_path / "s.toml"
    scene.write_text("[camera]\nresolution = 24\n[basis]\nm = 12\ndelta_deg = 25.0\n"
                     "[render]\nrung = \"distant\"\nspp = 6\nseries_spp = 40\noptical_spp = 20\n"
                     "optical_emitter_samples = 2\nemitter_samples = 3\n")
    out = tmp_path / "demo"
    r = cli("demo", "--scene", str(scene), "--out", str(out), "--series-spp", "48")
    assert r.returncode == 0, r.stderr
    assert "optical_spp 20 (scene file)" in r.stderr and "series_spp 48 (flag)" in r.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["settings_source"]["optical_spp"] == "scene file"
    assert s["settings_source"]["series_spp"] == "flag"
    rd = s["render"]
    assert rd["uniform"]["spp"] == 6 and "emitter_samples=3" in rd["uniform"]["integrator"]
    assert rd["optical"]["spp"] == 10 and "emitter_samples=2" in rd["optical"]["integrator"]
    assert rd["series"]["spp"] == 24  # two seeds of 48/2
    # stability (its full grids; map b alone is cheap) renders the series and the ± patterns
    # with the file's counts (--quick would set its own, as flags)
    st = tmp_path / "st"
    r = cli("stability", "--maps", "b", "--scene", str(scene), "--out", str(st), "--quiet")
    assert r.returncode == 0, r.stderr
    d = json.loads((st / "stability.json").read_text())["render"]
    assert d["optical"]["spp"] == 10 and "emitter_samples=2" in d["optical"]["integrator"]
    assert d["series_spp"] == 40
    # render takes [render] spp and emitter_samples for a per-pattern render
    r = cli("render", "--scene", str(scene), "--patterns", "uniform", "--out",
            str(tmp_path / "u.exr"), "--quiet")
    assert r.returncode == 0, r.stderr
    info = cli("info", str(tmp_path / "u.exr"))
    assert info.returncode == 0 and "spp: 6" in info.stdout.splitlines(), info.stdout


def test_split_sample_counts_need_two_everywhere(tmp_path):
    """The series and the ± patterns are rendered as two seeds of half the count each (the
    noise estimate is their difference), so 1 is refused the same way by the flag, the scene
    file and the dataclass, with one line naming the setting; 2 is accepted by all three."""
    for key in ("series_spp", "optical_spp"):
        with pytest.raises(ConfigError, match=f"{key} must be an integer >= 2"):
            DemoSettings(**{key: 1})
        assert getattr(DemoSettings(**{key: 2}), key) == 2
        p = tmp_path / f"{key}.toml"
        p.write_text(f"[render]\n{key} = 1\n")
        with pytest.raises(ConfigError, match=key):
            load_scene_config(str(p))
        p.write_text(f"[render]\n{key} = 2\n")
        assert getattr(load_scene_config(str(p)).render, key) == 2
        flag = "--" + key.replace("_", "-")
        r = cli("demo", "--out", str(tmp_path / "d"), flag, "1")
        assert r.returncode == 2 and flag in r.stderr and ">= 2" in r.stderr, r.stderr
        assert "Traceback" not in r.stderr and not (tmp_path / "d").exists()


def test_scene_config_is_typed_and_changed_only_by_validated_copies(tmp_path):
    """A loaded scene is one dataclass per section; ``replace`` returns a validated copy
    (the original unchanged), records the keys it set, keeps defaults that follow another
    key following it (the rim 2f when f changes), and the recorded dictionary rebuilds the
    same configuration."""
    import dataclasses

    from catadioptric.pipeline.settings import RenderSettings, SceneConfig
    from catadioptric.simulator.optics.geometry import DeviceGeometry
    p = tmp_path / "s.toml"
    p.write_text("[device]\nfocal_length_mm = 40.0\n[render]\nspp = 8\n")
    cfg = load_scene_config(str(p))
    assert isinstance(cfg.device, DeviceGeometry) and isinstance(cfg.render, RenderSettings)
    assert cfg.device.rim_radius_mm == 80.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.render.spp = 9
    new = cfg.replace(device={"focal_length_mm": 45.0}, render={"spp": 9, "rung": None})
    assert (new.device.rim_radius_mm, new.render.spp, cfg.render.spp) == (90.0, 9, 8)
    assert [new.source("render", k) for k in ("spp", "rung", "emitter_samples")] == [
        "flag", "default", "default"]
    assert cfg.source("render", "spp") == "scene file"
    assert new.source("device", "focal_length_mm") == "flag"
    with pytest.raises(ConfigError, match=r"^here: \[render\] spp = 0: must be"):
        cfg.replace(where="here", render={"spp": 0})
    with pytest.raises(ConfigError, match=r"\[render\] unknown key 'sp'"):
        cfg.replace(render={"sp": 1})
    # optics that no longer fit the mirror are refused with the section named
    with pytest.raises(ConfigError, match=r"\[optics\] lens_radius_mm"):
        cfg.replace(device={"focal_length_mm": 60.0})
    back = SceneConfig.from_dict(json.loads(json.dumps(new.to_dict())))
    assert back == new


def test_a_sweep_takes_the_scene_files_series_spp(tmp_path):
    """The sweep's accuracy objectives render the series with its scene file's ``[render]
    series_spp`` unless the sweep file's ``[objective_settings]`` sets one (read from the
    configuration each point renders, without running the sweep)."""
    from catadioptric.sweep.objectives import accuracy_config
    from catadioptric.sweep.spec import grid_points, load_sweep, point_config
    (tmp_path / "s.toml").write_text("[render]\nseries_spp = 40\n")
    body = ('[sweep]\nscene = "s.toml"\nobjectives = ["accuracy_fda"]\n'
            '[grid]\n"optics.mirror_alpha" = [0.1]\n')
    for extra, want in (("", 40), ("[objective_settings]\nseries_spp = 24\n", 24)):
        f = tmp_path / "sweep.toml"
        f.write_text(body + extra)
        spec = load_sweep(str(f))
        cfg = accuracy_config(point_config(spec, grid_points(spec)[0]), spec["settings"])
        assert cfg.render.series_spp == want
        assert cfg.camera.resolution == spec["settings"].accuracy_resolution
