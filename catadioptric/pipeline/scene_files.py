"""Scene files written back: a TOML scene (the tables ``load_scene_config`` reads) with some
values changed, e.g. the device as ``catadioptric calibrate`` fitted it.

Only what scene files hold is written: tables of sections, ``[[object]]`` arrays of tables,
and values that are strings, booleans, numbers, lists of them and inline tables. Numbers are
written with ``repr`` (shortest round trip), so a file read back gives the same floats.
"""
from __future__ import annotations

import math
import os

from catadioptric.simulator.errors import InputError


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise InputError(f"a scene file holds finite numbers, not {v!r}")
        return repr(v)
    if isinstance(v, str):
        if "\n" in v:
            return '"""\n' + v.replace("\\", "\\\\").replace('"""', '\\"""') + '"""'
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_value(x)}" for k, x in v.items()) + " }"
    raise InputError(f"a scene file cannot hold {type(v).__name__} values")


def scene_text(data: dict, header: str = "") -> str:
    """The TOML text of ``data`` (top-level scalars first, then one table per section and
    ``[[name]]`` for lists of tables)."""
    lines = [f"# {h}" for h in header.splitlines()] if header else []
    for k, v in data.items():
        if not isinstance(v, dict) and not (isinstance(v, list) and v
                                            and all(isinstance(e, dict) for e in v)):
            lines.append(f"{k} = {_value(v)}")
    for k, v in data.items():
        if isinstance(v, dict):
            lines += ["", f"[{k}]"] + [f"{kk} = {_value(x)}" for kk, x in v.items()]
        elif isinstance(v, list) and v and all(isinstance(e, dict) for e in v):
            for e in v:
                lines += ["", f"[[{k}]]"] + [f"{kk} = {_value(x)}" for kk, x in e.items()]
    return "\n".join(lines) + "\n"


def read_scene_tables(path: str) -> dict:
    """A scene file's tables as read (validated by loading it first)."""
    from catadioptric.pipeline.settings import _read_toml, load_scene_config
    load_scene_config(path)
    return _read_toml(path)


def rebased(data: dict, folder: str) -> dict:
    """``data`` of a scene file in ``folder`` with its mesh and Gerber paths made absolute,
    so that the file can be written elsewhere."""
    data = dict(data)
    if isinstance(data.get("object"), list):
        data["object"] = [{**o, "mesh": os.path.abspath(os.path.join(folder, o["mesh"]))}
                          if isinstance(o, dict) and "mesh" in o else o
                          for o in data["object"]]
    if isinstance(data.get("gerber"), dict):
        g = dict(data["gerber"])
        for layer, p in list(g.items()):
            if isinstance(p, str) and os.path.splitext(p)[1]:
                cand = os.path.join(folder, p)
                if os.path.exists(cand):
                    g[layer] = os.path.abspath(cand)
        data["gerber"] = g
    return data


def write_scene(path: str, data: dict, *, header: str = "") -> None:
    """Write ``data`` as a scene file, atomically; it must load (checked before the rename)."""
    from catadioptric.pipeline.settings import load_scene_config
    from catadioptric.simulator.files.io import atomic_path
    with atomic_path(path, suffix=".toml") as tmp:
        with open(tmp, "w", encoding="utf-8") as f:
            f.write(scene_text(data, header))
        load_scene_config(tmp)


__all__ = ["scene_text", "read_scene_tables", "rebased", "write_scene"]
