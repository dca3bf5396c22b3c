"""``[render] rung = "auto"``, the default of every command that renders: the distant rung
only where the rung error table (stability map c) puts its error for the object's size
within ``rung_error``, else the device. Oracles: the object's radius from the pixel grid in
closed form, the table's value by hand interpolation of a table written here."""
import json
import math

import pytest

from catadioptric.pipeline.settings import ConfigError
from catadioptric.pipeline.request import configure
from catadioptric.pipeline.rung import choose_rung, resolve_rung
from catadioptric.simulator.errors import InputError


def _table(path, curve=None, f="50", a="0.2"):
    curve = curve or {"4": 0.02, "6": 0.06, "8": 0.10}
    path.write_text(json.dumps({"table": {f: {a: curve}}}))
    return str(path)


def test_the_default_board_renders_on_the_device_and_says_why(capsys):
    """The built-in 20 mm board fills the 18 mm field: labelled pixel centres reach the
    corner pixel, √2·(9 − ½·18/64) mm from F at the probe's 64² px; the shipped table's
    error at its largest radius (8 mm, f 50 mm, α 0.2) is 0.46, far above 0.05."""
    cfg = configure(None)
    assert cfg.render.rung == "auto" and cfg.render.rung_error == 0.05
    out, choice = resolve_rung(cfg)
    assert out.render.rung == "device" and choice["rung"] == "device"
    assert choice["object_radius_mm"] == pytest.approx(math.sqrt(2) * (9 - 0.5 * 18 / 64),
                                                       abs=1e-3)
    assert choice["distant_error"] > 0.3 and choice["extrapolated"]
    err = capsys.readouterr().err.strip()
    assert err.startswith("rung: device (auto: object radius 12.5 mm") and "0.05" in err
    # and what the transport ladder measured for the depth rendered, on a line of its own
    lines = err.splitlines()
    assert len(lines) == 2 and lines[1].startswith(
        "transport: 4 scattering events, the walk through the objects (the full transport; "
        "the series' walk pass averaged within each class over 5² px); the transport "
        "ladder's pcb at 96²: every cap of every class within max(2 %, 3 SE) of 7 events"), lines
    old = configure(None, rung="device").replace(
        where="test", render={"object_interreflection": False, "mirror_scatters": 2})
    resolve_rung(old)
    assert capsys.readouterr().err.strip().startswith(
        "transport: 2 scattering events, the walk on the mirror: the object's own light is "
        "direct (on the default board that misses up to 13 % of a silver cap")
    # a given rung is kept, and nothing is chosen
    kept, none = resolve_rung(configure(None, rung="distant"))
    assert kept.render.rung == "distant" and none is None


def test_the_table_decides_by_interpolation(tmp_path):
    """A table written here: the error at a 6.3 mm object is interpolated between its 6 and
    8 mm entries (by hand: 0.06 + 0.3/2 · 0.04 = 0.066); below the bound → distant, above
    → device; an object beyond the table's radii, or a device beyond its focal lengths or
    roughnesses, gets the device whatever the bound, and says why."""
    small = tmp_path / "small.toml"  # a 12 mm board in a 9 mm field: radius ≈ 6.2 mm
    small.write_text("[pcb]\nsize_mm = 12.0\n[camera]\nfield_mm = 9.0\n")
    cfg = configure(str(small))
    r = math.sqrt(2) * (4.5 - 0.5 * 9 / 64)
    expect = 0.06 + (r - 6) / 2 * 0.04
    t = _table(tmp_path / "t.json")
    c = choose_rung(cfg, bound=expect + 1e-3, table_path=t, quiet=True)
    assert c["object_radius_mm"] == pytest.approx(r, abs=1e-3)
    assert c["distant_error"] == pytest.approx(expect, abs=1e-4) and c["rung"] == "distant"
    assert choose_rung(cfg, bound=expect - 1e-3, table_path=t, quiet=True)["rung"] == "device"
    # the scene's own bound is what resolve_rung applies
    loose = cfg.replace(render={"rung_error": 0.5})
    assert resolve_rung(loose, table_path=t, quiet=True)[0].render.rung == "distant"
    for scene, word in ((cfg.replace(device={"focal_length_mm": 30.0}), "f 30 mm outside"),
                        (cfg.replace(optics={"mirror_alpha": 0.4}), "α 0.4 outside"),
                        (configure(None), "radius beyond")):  # the 20 mm board
        c = choose_rung(scene, bound=1.0, table_path=t, quiet=True)
        assert c["rung"] == "device" and word in c["why"], c["why"]


@pytest.mark.parametrize("body, word", [
    (None, "needs the rung error table"),
    ("[1, 2]", "not a rung error table"),
    ('{"table": {"50": {"0.2": {"4": "x"}}}}', "not a rung error table"),
    ('{"table": {}}', "no entries"),
    ('{"tab', "not a rung error table"),
])
def test_a_bad_table_is_one_line(tmp_path, body, word):
    path = tmp_path / "t.json"
    if body is not None:
        path.write_text(body)
    with pytest.raises(InputError, match=word) as e:
        choose_rung(configure(None), bound=0.05, table_path=str(path), quiet=True)
    assert "\n" not in str(e.value)


def test_bad_rung_settings_are_refused(tmp_path):
    for body, word in (('rung = "telescope"', "rung"), ("rung_error = 0", "rung_error"),
                       ("rung_error = nan", "rung_error"), ('rung_error = "x"', "rung_error")):
        f = tmp_path / "s.toml"
        f.write_text(f"[render]\n{body}\n")
        with pytest.raises(ConfigError, match=word):
            configure(str(f))


def test_render_records_the_choice(tmp_path):
    """``render`` at the scene's default: the device rung, and the choice in the metadata."""
    from clirun import run_cli

    from catadioptric.simulator.files.exr import read_series
    out = tmp_path / "s.exr"
    r = run_cli("render", "--patterns", "basis:4", "--delta", "25", "--res", "8", "--spp", "2",
                "--out", out)
    assert r.returncode == 0, r.stderr
    assert "rung: device (auto: object radius" in r.stderr
    meta = read_series(str(out))[3]
    assert meta["rung"] == "device" and meta["rung_choice"]["rung"] == "device"
    assert meta["rung_choice"]["bound"] == 0.05
