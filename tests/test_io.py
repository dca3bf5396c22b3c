import json
import os

import numpy as np
import pytest

from catadioptric.simulator.files.io import atomic_path, write_json, write_npz


def test_npz_round_trip(tmp_path):
    p = tmp_path / "a.npz"
    write_npz(p, x=np.arange(5.0), y=np.eye(2))
    d = np.load(p)
    assert d["x"].tolist() == [0, 1, 2, 3, 4] and d["y"].shape == (2, 2)
    assert os.listdir(tmp_path) == ["a.npz"]


def test_json_round_trip(tmp_path):
    p = tmp_path / "s.json"
    write_json(p, {"a": np.float32(1.5), "b": np.arange(3)})
    assert json.loads(p.read_text()) == {"a": 1.5, "b": [0, 1, 2]}


def test_failed_write_leaves_old_file_and_no_temp(tmp_path):
    p = tmp_path / "keep.json"
    p.write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_path(p) as tmp:
            with open(tmp, "w") as f:
                f.write("partial")
            raise RuntimeError("interrupted")
    assert p.read_text() == "old"
    assert os.listdir(tmp_path) == ["keep.json"]


def test_written_files_get_umask_permissions(tmp_path):
    old = os.umask(0o022)
    try:
        write_json(tmp_path / "p.json", {})
    finally:
        os.umask(old)
    assert (os.stat(tmp_path / "p.json").st_mode & 0o777) == 0o644
