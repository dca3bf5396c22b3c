"""Every key of every section of every shipped scene file is validated at load time.

Each value of each shipped scene file (scenes/pcb.toml and the suite) is replaced in turn
by values no key accepts — non-finite, huge, of the wrong type, and (where the key has a
sign or a name) negative or unknown — and the file must be refused by
:func:`catadioptric.pipeline.settings.load_scene_config` with one line that names the key, before
anything is built. Through the command line the same is one line on stderr, exit 2, no
traceback, nothing written. Empty and truncated weight files are bad input too.
"""
import glob
import math
import os

import numpy as np
import pytest

from catadioptric.pipeline import settings as config
from catadioptric.cli import main
from catadioptric.simulator.errors import InputError

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SHIPPED = [os.path.join(ROOT, "scenes", "pcb.toml")] + sorted(
    glob.glob(os.path.join(ROOT, "scenes", "suite", "*.toml")))
#: keys whose values may be negative (a signed position or angle)
SIGNED = {"translate_mm", "rotate_deg", "brush_direction_deg", "matrix", "lens_z_mm"}
#: keys whose values are free text (any string is a valid name)
FREE_TEXT = {"description", "label", "name"}


def _leaves(d, path=()):
    """(path, value) of every scalar and every element of a list of scalars."""
    if isinstance(d, dict):
        for k, v in d.items():
            yield from _leaves(v, path + (k,))
    elif isinstance(d, list) and d and all(isinstance(e, dict) for e in d):
        for i, e in enumerate(d):
            yield from _leaves(e, path + (i,))
    elif isinstance(d, list):
        yield path, d
        for i, e in enumerate(d):
            yield path + (i,), e
    else:
        yield path, d


def _set(d, path, value):
    import copy
    d = copy.deepcopy(d)
    node = d
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = value
    return d


def _key(path):
    return next(k for k in reversed(path) if isinstance(k, str))


def _bad_values(path, value):
    key = _key(path)
    if isinstance(value, bool):
        return [1, "yes"]
    if isinstance(value, (int, float)):
        bad = [math.nan, math.inf, -math.inf, 1e30, -1e30, "1", True]
        if key not in SIGNED:
            bad.append(-1)
        if key.endswith("seed"):
            bad += [0.5, 2 ** 63]
        return bad
    if isinstance(value, str):
        bad = [1, 2.5, True]
        if key not in FREE_TEXT and not (len(path) >= 2 and path[-2] == "labels"):
            bad.append("no-such-" + key)
        return bad
    if isinstance(value, list):
        return ["x", -1, [math.nan], [1e30]]
    raise AssertionError(f"unexpected value {value!r} at {path}")


def _raw(path):
    return config._read_toml(path)


def test_the_shipped_scene_files_load():
    for path in SHIPPED:
        config.load_scene_config(path)


@pytest.mark.parametrize("scene", SHIPPED, ids=[os.path.relpath(p, ROOT) for p in SHIPPED])
def test_every_key_mutated_is_refused_in_one_line(scene, monkeypatch):
    raw = _raw(scene)
    tried = 0
    for path, value in _leaves(raw):
        for bad in _bad_values(path, value):
            mutated = _set(raw, path, bad)
            monkeypatch.setattr(config, "_read_toml", lambda p, m=mutated: m)
            with pytest.raises(InputError) as e:
                config.load_scene_config(scene)
            msg = str(e.value)
            where = f"{'.'.join(map(str, path))} = {bad!r}"
            assert "\n" not in msg.strip(), (where, msg)
            assert _key(path) in msg or (path[0] == "gerber" and path[1] in msg), (where, msg)
            tried += 1
    assert tried >= 10


# the command line: the values reported as tracebacks, and every section once
CLI_CASES = [
    ("[pcb]\nlayout_seed = -1.0\n", "layout_seed"),
    ("[pcb]\nlayout_seed = nan\n", "layout_seed"),
    ("[pcb]\ntexture_seed = 1e30\n", "texture_seed"),
    ("[pcb]\ntexture_seed = \"one\"\n", "texture_seed"),
    ("[device]\nfocal_length_mm = inf\n", "focal_length_mm"),
    ("[optics]\nmirror_material = \"Unobtainium\"\n", "mirror_material"),
    ("[basis]\nm = 1e30\n", "m"),
    ("[camera]\nhdr_exposures = [1.0, nan]\n", "hdr_exposures"),
    ("[projector]\nbits = -1\n", "bits"),
    ("[render]\nspp = true\n", "spp"),
]


@pytest.mark.parametrize("text, key", CLI_CASES, ids=[k for _, k in CLI_CASES])
def test_bad_keys_on_the_command_line(tmp_path, capsys, text, key):
    scene = tmp_path / "bad.toml"
    scene.write_text(text)
    out = tmp_path / "out"
    out.mkdir()
    assert main(["render", "--scene", str(scene), "--out", str(out / "s.exr"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert key in err and "bad.toml" in err
    assert os.listdir(out) == []


def _weights(tmp_path):
    """Empty and truncated weight files of every format the CLI reads."""
    good = np.ones((2, 12))
    np.save(tmp_path / "good.npy", good)
    data = (tmp_path / "good.npy").read_bytes()
    files = {"empty.npy": b"", "header_only.npy": data[:64], "truncated.npy": data[:-40],
             "empty.json": b"", "truncated.json": b'{"weights": [[1, 2, 3], [4,',
             "not_a_table.json": b'{"weights": {"a": 1}}', "strings.json": b'[["a", "b"]]',
             "ragged.json": b"[[1, 2], [3]]", "names.json": b'{"weights": [[1, 2]], '
                                                            b'"names": [["x"]]}',
             "empty.txt": b"", "truncated.csv": b"1,2,3\n4,5", "garbage.txt": b"\x00\x01\x02"}
    for name, blob in files.items():
        (tmp_path / name).write_bytes(blob)
    return [tmp_path / n for n in files]


def test_empty_and_truncated_weight_files(tmp_path, capsys):
    from catadioptric.pipeline.pattern_files import read_weights
    out = tmp_path / "out"
    out.mkdir()
    for path in _weights(tmp_path):
        with pytest.raises(InputError):
            read_weights(str(path))
        rc = main(["render", "--patterns", str(path), "--res", "8", "--spp", "1",
                   "--out", str(out / "s.exr"), "--quiet"])
        err = capsys.readouterr().err
        assert rc == 2, (path.name, err)
        assert "Traceback" not in err and len(err.strip().splitlines()) == 1, (path.name, err)
        assert path.name in err, err
        assert os.listdir(out) == []
