"""The device rung's transport depth: how many scattering events the camera-side renders
follow (``[render] mirror_scatters``), chosen or judged from the transport ladder.

The ladder (``python -m benchmarks.transport_ladder``; shipped reduced as
``catadioptric/pipeline/data/transport_ladder.json``) renders the default board and the
suite's glossy scenes (``two_paints``, ``brushed_aluminium``) at 32², 48² and 96² with the
full transport (the walk through the objects) at 3, 4 and 5 events with the walk's pass
filtered (``walk_filter_px`` 2) and at 4 and 5 unfiltered, and per class and cap compares
each with 7 events, unfiltered (the event-converged reference). A depth is *enough* for a
scene, size and walk filter where no class has more than :data:`ALLOWED_BEYOND` cap beyond
max(2 %, 3 SE) of the reference: with 60 caps per class an unbiased transport puts about
one of a scene's 120–180 caps beyond 3 SE by chance (the table's ``expected_beyond``, from
the SE's degrees of freedom; docs/device-rung.md).

``[render] mirror_scatters = "auto"``: the fewest events that are enough, with the scene's
walk filter, for the ladder's scene whose materials hold the scene's, at the ladder's size
nearest the camera's (the most the ladder measured where none is enough); a scene the
ladder did not render (other materials, another mirror or focal length, another walk
filter) gets the most events any ladder scene needed.
Every device-rung command says on its ``transport:`` line what the ladder measured for the
depth it renders (:func:`transport_words`).
"""
from __future__ import annotations

import json
import math

from catadioptric.simulator.errors import InputError

from catadioptric.pipeline.settings import SceneConfig

#: caps per class allowed beyond max(2 %, 3 SE) of the reference for a depth to be enough
ALLOWED_BEYOND = 1
#: what the board's built-in generator's materials are called here
PCB_MATERIALS = ("pcb gold (Au)", "pcb silver (Ag)", "pcb solder mask")


def scene_materials(cfg: SceneConfig) -> tuple[str, ...]:
    """The scene's materials, sorted: library names (inline BSDF tables as "inline"), the
    built-in board's three as :data:`PCB_MATERIALS`."""
    obj = cfg.object
    if obj["kind"] == "pcb":
        return PCB_MATERIALS
    if obj["kind"] == "gerber":
        mats = obj.get("materials", {}).values()
    else:
        mats = [o.get("material", "paint_matte") for o in obj.get("objects", [])]
    return tuple(sorted({m if isinstance(m, str) else "inline" for m in mats}))


def _class_entry(v: dict) -> dict:
    """A class's caps beyond and its worst cap: the worst beyond the bound where any is
    (the largest bias over its bound), else the largest bias."""
    caps = v["caps_beyond"] or range(len(v["bias"]))
    score = (lambda j: abs(v["bias"][j]) / max(0.02, 3 * v["se"][j])) if v["caps_beyond"] \
        else (lambda j: abs(v["bias"][j]))
    j = max(caps, key=score)
    return {"beyond": len(v["caps_beyond"]), "caps_beyond": v["caps_beyond"],
            "expected_beyond": v.get("expected_beyond"),
            "worst": v["bias"][j], "worst_se": v["se"][j], "worst_cap": j}


def ladder_table(ladder: dict, scenes: dict) -> dict:
    """The shipped table from a transport ladder's results (``transport_ladder.json``):
    per scene (``scenes``: name → its materials, focal length [mm] and mirror α), size and
    walk filter's radius [px] ("2", "0"), per depth of the full transport and class, the
    caps beyond max(2 %, 3 SE) of the reference, how many chance alone puts there, and the
    worst cap's bias ± SE (among those beyond where any is). Each rung's transport is read
    from its fields (``transport``: events, object_interreflection, walk_filter_px)."""
    out = {"source": "benchmarks/results/transport_ladder.json",
           "command": ladder.get("command"), "machine": ladder.get("machine"),
           "created": ladder.get("created"), "reference_events": ladder["reference_events"],
           "allowed_beyond": ALLOWED_BEYOND, "scenes": {}}
    for name, by_size in ladder["scenes"].items():
        sizes = {}
        for res, entry in by_size.items():
            filters: dict = {}
            for rung, per in entry["rungs"].items():
                t = entry["transport"][rung]
                if not t["object_interreflection"]:
                    continue
                filters.setdefault(str(t["walk_filter_px"]), {})[str(t["events"])] = {
                    c: _class_entry(v) for c, v in per.items()}
            sizes[res] = {f: dict(sorted(d.items(), key=lambda kv: int(kv[0])))
                          for f, d in sorted(filters.items(), reverse=True)}
        out["scenes"][name] = {**scenes[name], "sizes": sizes}
    return out


def read_transport_table(path: str | None = None) -> dict:
    """The transport table (default: the one shipped). One-line errors for a missing or
    malformed file."""
    import importlib.resources
    if path is None:
        path = str(importlib.resources.files("catadioptric.pipeline").joinpath(
            "data/transport_ladder.json"))
    try:
        with open(path, encoding="utf-8") as f:
            table = json.load(f)
        ok = all(isinstance(s["sizes"], dict) and s["materials"] for s in table["scenes"].values())
    except FileNotFoundError:
        raise InputError(f"transport table {path} not found (written by "
                         "`python -m benchmarks.transport_ladder --table`)") from None
    except (ValueError, KeyError, TypeError, AttributeError):
        ok = False
    if not ok:
        raise InputError(f"{path}: not a transport table")
    return table


def ladder_entry(cfg: SceneConfig, table: dict) -> tuple[str | None, str | None, str]:
    """(ladder scene, size, why) for ``cfg``: the ladder scene with the fewest materials
    that holds all the scene's, on the same device (focal length and mirror α within 1 %),
    at the ladder's size nearest the camera's (in log ratio); (None, None, why) where there
    is none."""
    mats = set(scene_materials(cfg))
    f0, a0 = cfg.device.focal_length_mm, cfg.optics.mirror_alpha
    fits = [(len(s["materials"]), name) for name, s in table["scenes"].items()
            if mats <= set(s["materials"])
            and math.isclose(s["focal_length_mm"], f0, rel_tol=0.01)
            and math.isclose(s["mirror_alpha"], a0, rel_tol=0.01)]
    if not fits:
        return None, None, (f"not on the transport ladder (its materials {sorted(mats)}, f "
                            f"{f0:g} mm, mirror α {a0:g})")
    name = min(fits)[1]
    res = cfg.camera.resolution
    size = min(table["scenes"][name]["sizes"], key=lambda r: abs(math.log(int(r) / res)))
    return name, size, f"the transport ladder's {name} at {size}²"


def enough(depth: dict) -> bool:
    """Whether a depth's classes each have at most :data:`ALLOWED_BEYOND` caps beyond."""
    return all(v["beyond"] <= ALLOWED_BEYOND for v in depth.values())


def needed(depths: dict) -> tuple[int, bool]:
    """(events, enough) of one ladder entry ({events: per class}): the fewest events that
    are :func:`enough`, else the most measured and False."""
    ok = [int(k) for k, d in depths.items() if enough(d)]
    return (min(ok), True) if ok else (max(int(k) for k in depths), False)


def _depths(table: dict, name: str, size: str, filter_px: int) -> dict | None:
    """{events: per class} of one ladder entry for the walk filter's radius [px] (None
    where the ladder did not render that filter)."""
    return table["scenes"][name]["sizes"][size].get(str(filter_px))


def _most_needed(table: dict, filter_px: int) -> int:
    """The most events any ladder scene and size needed with this walk filter (with any,
    where the ladder did not render it)."""
    entries = [(f, d) for s in table["scenes"].values() for by_filter in s["sizes"].values()
               for f, d in by_filter.items()]
    same = [d for f, d in entries if f == str(filter_px)]
    return max(needed(d)[0] for d in (same or [d for _, d in entries]))


def choose_events(cfg: SceneConfig, table: dict | None = None) -> dict:
    """``mirror_scatters = "auto"``: ``{"events", "why", "scene", "size"}``, the fewest
    events of the full transport, with the scene's walk filter, that the ladder found
    enough for this scene and size (module docstring)."""
    table = table or read_transport_table()
    filt = cfg.render.walk_filter_px
    name, size, where = ladder_entry(cfg, table)
    depths = None if name is None else _depths(table, name, size, filt)
    if depths is None:
        k = _most_needed(table, filt)
        if name is not None:
            where = f"{where} did not render the walk filter {filt} px"
        return {"events": k, "scene": None, "size": None,
                "why": f"{where}: {k}, the most any ladder scene needed"}
    k, ok = needed(depths)
    why = (f"the fewest events with every class ≤ {ALLOWED_BEYOND} cap beyond max(2 %, 3 SE) "
           f"of {table['reference_events']} events" if ok else
           f"none of {', '.join(depths)} events leaves every class ≤ {ALLOWED_BEYOND} cap "
           "beyond; the most measured")
    return {"events": k, "scene": name, "size": size, "why": f"{where}: {why}"}


def _pct(x: float) -> str:
    """A relative value in per cent, two decimals below 1 % (so that 0.04 % is not 0.0 %)."""
    return f"{x:+.2%}" if abs(x) < 0.01 else f"{x:+.1%}"


def _chance(v: dict) -> str:
    e = v.get("expected_beyond")
    return "" if e is None else f", {e:.1f} expected by chance"


def measured_words(cfg: SceneConfig, k: int, table: dict) -> str:
    """What the ladder measured for ``k`` events of the full transport with the scene's
    walk filter on this scene's ladder entry, in words (nothing where the scene, that
    filter or that depth is not on the ladder)."""
    name, size, where = ladder_entry(cfg, table)
    if name is None:
        return where
    filt = cfg.render.walk_filter_px
    depths = _depths(table, name, size, filt)
    if depths is None:
        return f"{where} did not render the walk filter {filt} px"
    depth = depths.get(str(k))
    ref = table["reference_events"]
    if depth is None:
        return f"{where} did not render {k} events with the walk filter {filt} px"
    beyond = {c: v for c, v in depth.items() if v["beyond"]}
    if not beyond:
        worst = max(depth.items(), key=lambda cv: abs(cv[1]["worst"]))
        return (f"{where}: every cap of every class within max(2 %, 3 SE) of {ref} events "
                f"(worst {worst[0]} {_pct(worst[1]['worst'])} ± "
                f"{_pct(worst[1]['worst_se'])[1:]})")
    return (f"{where}, against {ref} events: " + "; ".join(
        f"{c} {v['beyond']} cap{'s' if v['beyond'] > 1 else ''} beyond max(2 %, 3 SE) "
        f"(cap {v['worst_cap']} {_pct(v['worst'])} ± {_pct(v['worst_se'])[1:]}{_chance(v)})"
        for c, v in beyond.items()) + ", every other cap within")


def transport_words(cfg: SceneConfig, table: dict | None = None) -> str:
    """What the device rung's camera-side renders follow and what the transport ladder
    measured for it, in words (the console's ``transport:`` line)."""
    k = cfg.render.mirror_scatters
    if not cfg.render.object_interreflection:
        return (f"{k} scattering events, the walk on the mirror: the object's own light is "
                "direct (on the default board that misses up to 13 % of a silver cap; "
                "[render] object_interreflection = true, the default, renders the full "
                "transport: docs/device-rung.md)")
    filt = cfg.render.walk_filter_px
    walk = (f"the series' walk pass averaged within each class over {2 * filt + 1}² px"
            if filt else "the walk unfiltered")
    head = f"{k} scattering events, the walk through the objects (the full transport; {walk})"
    try:
        table = table or read_transport_table()
    except InputError as e:
        return f"{head}; {e}"
    said = measured_words(cfg, k, table)
    auto = choose_events(cfg, table)
    if auto["scene"] is None:
        fewer = f"; mirror_scatters = \"auto\" would render {auto['events']}, the most any needed"
    else:
        fewer = (f"; {auto['events']} would be enough here ([render] mirror_scatters = "
                 "\"auto\")" if auto["events"] < k else "")
    return f"{head}; {said}{fewer}: docs/device-rung.md"


__all__ = ["scene_materials", "ladder_table", "read_transport_table", "ladder_entry",
           "needed", "choose_events", "measured_words", "transport_words", "ALLOWED_BEYOND"]
