"""The rung a scene renders on: ``[render] rung = "auto"`` (the default) resolved to the
cheapest rung whose measured error for the object's size is within ``[render] rung_error``
— the distant rung where the rung error table (``catadioptric stability --maps c``, shipped
as ``catadioptric/pipeline/data/rung_errors.json``) puts the distant series within that relative RMS
of the device's, else the device. Every command that renders resolves it here
(:func:`resolve_rung`) before it builds the scene, and records the choice."""
from __future__ import annotations

import json
import math
import os
import sys

import numpy as np

from catadioptric.simulator.errors import InputError

from catadioptric.pipeline.settings import SceneConfig


def resolve_rung(cfg: SceneConfig, *, table_path: str | None = None, quiet: bool = False
                 ) -> tuple[SceneConfig, dict | None]:
    """The scene on a concrete rung: ``[render] rung = "auto"`` (the default) resolved by
    :func:`choose_rung` within ``[render] rung_error``. Every command that renders goes
    through here. Returns ``(cfg, choice)``; ``choice`` is None where the rung was given, else
    what was chosen and why (recorded in the commands' metadata). ``[render] mirror_scatters
    = "auto"`` is resolved here too (:func:`catadioptric.pipeline.transport.choose_events`;
    the configuration records it), and the device rungs' ``transport:`` line says what the
    transport ladder measured for the depth rendered."""
    from catadioptric.pipeline.transport import (choose_events, read_transport_table,
                                                 transport_words)
    choice, transport_table = None, None
    if cfg.render.mirror_scatters == "auto":
        transport_table = read_transport_table()
        events = choose_events(cfg, transport_table)
        cfg = cfg.replace(where="transport auto", render={"mirror_scatters": events["events"]})
        if not quiet:
            print(f"mirror_scatters: {events['events']} (auto: {events['why']})",
                  file=sys.stderr)
    if cfg.render.rung == "auto":
        choice = choose_rung(cfg, bound=cfg.render.rung_error, table_path=table_path,
                             quiet=quiet)
        cfg = cfg.replace(where="rung auto", render={"rung": choice["rung"]})
    if not quiet and cfg.render.rung in ("device", "collimated"):
        print(f"transport: {transport_words(cfg, transport_table)}", file=sys.stderr)
    return cfg, choice


def object_radius(cfg: SceneConfig) -> float:
    """The object's radius [mm]: the largest distance from F of a pixel centre that sees a
    labelled surface (at ≤ 64² px, on the distant rung with one cap: the labels need no
    render and no basis)."""
    from catadioptric.pipeline.setup import build_setup
    probe = cfg.replace(where="rung auto", render={"rung": "distant"}, basis={"m": 1},
                        camera={"resolution": min(cfg.camera.resolution, 64)})
    setup = build_setup(probe)
    pts = setup.scene.pixel_points(1)[:, :, 0, :].reshape(-1, 2)
    lab = setup.labels.ravel()
    if not np.any(lab >= 0):
        raise InputError("rung auto: the scene has no labelled pixels to size the object by; "
                         "set [render] rung")
    return float(np.hypot(pts[lab >= 0, 0], pts[lab >= 0, 1]).max())


def read_rung_table(table_path: str | None = None) -> tuple[str, dict]:
    """(path, table) of a rung error table (default: the one shipped,
    ``catadioptric/pipeline/data/rung_errors.json``, from ``catadioptric stability --maps c``):
    focal length [mm] → α → object radius [mm] → relative RMS error. One-line errors for a
    missing or malformed file."""
    import importlib.resources
    if table_path is None:
        table_path = str(importlib.resources.files("catadioptric.pipeline").joinpath(
            "data/rung_errors.json"))
    if not os.path.isfile(table_path):
        raise InputError(f"rung auto needs the rung error table {table_path}; make one with "
                         "`catadioptric stability --maps c` (DIR/rung_errors.json) and pass "
                         "--rung-table, or set [render] rung")
    bad = InputError(f"--rung-table {table_path}: not a rung error table (write one with "
                     "`catadioptric stability --maps c`)")
    try:
        with open(table_path, encoding="utf-8") as f:
            raw = json.load(f)["table"]
        table = {}
        for fk, by_a in raw.items():
            for ak, curve in by_a.items():
                pts = {float(r): float(e) for r, e in curve.items()}
                if pts and all(math.isfinite(r) and math.isfinite(e) and e >= 0
                               for r, e in pts.items()):
                    table.setdefault(float(fk), {})[float(ak)] = pts
    except (ValueError, KeyError, TypeError, AttributeError, UnicodeDecodeError):
        raise bad from None
    if not table:
        raise InputError(f"--rung-table {table_path}: the table holds no entries")
    return os.path.abspath(table_path), table


def choose_rung(cfg, *, bound: float, table_path: str | None = None, quiet: bool = False
                ) -> dict:
    """``rung auto``: the cheapest rung whose measured error for the scene's object size is
    within ``bound`` — the distant rung where the stability map (c) found the distant series
    within ``bound`` (relative RMS) of the device's over a disk as large as the object, else
    the device. The object's radius is :func:`object_radius`. The table's entry is the one of
    the nearest focal length and roughness; a device outside the table's span (more than 10 %
    beyond its focal lengths, or α outside its roughnesses ± 0.05), or an object larger than
    its largest radius, gets the device rung: the table says nothing there."""
    path, table = read_rung_table(table_path)
    radius = object_radius(cfg)
    f0, a0 = cfg.device.focal_length_mm, cfg.optics.mirror_alpha
    fk = min(table, key=lambda k: abs(k - f0))
    ak = min(table[fk], key=lambda k: abs(k - a0))
    rs, es = zip(*sorted(table[fk][ak].items()))
    err = float(np.interp(radius, rs, es))
    fs, als = sorted(table), sorted(table[fk])
    beyond = radius > rs[-1]
    outside = []
    if not (0.9 * fs[0] <= f0 <= 1.1 * fs[-1]):
        outside.append(f"f {f0:g} mm outside the table's {fs[0]:g}–{fs[-1]:g} mm")
    if not (als[0] - 0.05 <= a0 <= als[-1] + 0.05):
        outside.append(f"α {a0:g} outside the table's {als[0]:g}–{als[-1]:g}")
    if beyond:
        outside.append(f"radius beyond the table's {rs[-1]:g} mm")
    rung = "distant" if err <= bound and not outside else "device"
    at = f"≥ {err:.3f}, the table's value at its largest radius" if beyond else f"{err:.3f}"
    why = (f"object radius {radius:.1f} mm → distant-rung error {at} (f {fk:g} mm, α {ak:g}"
           f"{'; ' + ', '.join(outside) if outside else ''}) "
           f"{'≤' if err <= bound else '>'} rung_error {bound:g}")
    choice = {"rung": rung, "why": why, "object_radius_mm": round(radius, 3),
              "distant_error": round(err, 4), "bound": bound, "table": path,
              "table_entry": {"focal_length_mm": fk, "alpha": ak},
              "outside_table": outside, "extrapolated": beyond}
    if not quiet:
        print(f"rung: {rung} (auto: {why})", file=sys.stderr)
    return choice


__all__ = ["resolve_rung", "choose_rung", "object_radius", "read_rung_table"]
