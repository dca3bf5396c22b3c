"""``[render] mirror_scatters = "auto"`` and the ``transport:`` line: the transport depth
from the transport ladder's table (:mod:`catadioptric.pipeline.transport`). Oracles: tables
written here, whose answers are read off by hand; the shipped table against the reduction
of the ladder's own results (``benchmarks/results/transport_ladder.json``)."""
import json
import os

import pytest

from catadioptric.pipeline.request import configure
from catadioptric.pipeline.rung import resolve_rung
from catadioptric.pipeline.series import DemoSettings
from catadioptric.pipeline.settings import ConfigError
from catadioptric.pipeline.transport import (PCB_MATERIALS, choose_events, ladder_table,
                                             read_transport_table, scene_materials,
                                             transport_words)
from catadioptric.simulator.errors import InputError

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _depth(beyond: int, worst=0.01, se=0.005, cap=3) -> dict:
    return {"beyond": beyond, "caps_beyond": list(range(beyond)), "worst": worst,
            "worst_se": se, "worst_cap": cap}


def _table(unfiltered=None, **sizes) -> dict:
    """One ladder scene, the built-in board on the default device, with per size
    {events: {class: caps beyond}} for the walk filtered over 5² px (and, where given,
    ``unfiltered``: {size: {events: …}} for the walk unfiltered)."""
    def depths(d):
        return {k: {c: _depth(n) for c, n in per.items()} for k, per in d.items()}
    by_size = {res[1:]: {"2": depths(d)} for res, d in sizes.items()}
    for res, d in (unfiltered or {}).items():
        by_size[res]["0"] = depths(d)
    return {"reference_events": 7, "scenes": {"board": {
        "materials": list(PCB_MATERIALS), "focal_length_mm": 50.0, "mirror_alpha": 0.2,
        "sizes": by_size}}}


TABLE = _table(s32={"3": {"a": 2, "b": 0}, "4": {"a": 1, "b": 1}, "5": {"a": 0, "b": 0}},
               s96={"3": {"a": 0, "b": 1}, "4": {"a": 0, "b": 0}, "5": {"a": 0, "b": 0}},
               s48={"3": {"a": 3, "b": 0}, "4": {"a": 2, "b": 0}, "5": {"a": 2, "b": 1}})


@pytest.mark.parametrize("res, events", [(32, 4), (24, 4), (96, 3), (200, 3), (48, 5),
                                         (40, 5)])
def test_auto_picks_the_fewest_events_the_ladder_found_enough(res, events):
    """By hand from TABLE: 32² — 3 events leave 2 caps of a beyond (> 1 allowed), 4 leave
    1 per class: 4; 96² — 3 already leave ≤ 1: 3; 48² — none is enough: the most measured,
    5, and it says so. Sizes between go to the nearest in log ratio (24 → 32, 40 → 48
    since |ln(40/48)| < |ln(40/32)|, 200 → 96)."""
    cfg = configure(None).replace(where="test", camera={"resolution": res})
    got = choose_events(cfg, TABLE)
    assert got["events"] == events and got["scene"] == "board"
    if events == 5:
        assert "none of 3, 4, 5 events" in got["why"]


def test_the_depth_is_chosen_for_the_scene_walk_filter():
    """The walk unfiltered (``walk_filter_px = 0``) reads the ladder's unfiltered depths: by
    hand, at 32² 4 unfiltered events leave 2 caps of a beyond and 5 none: 5 (where the
    filtered ones give 4); a filter the ladder did not render (1 px) gets the most any
    ladder entry needed with any filter (5 at 48², none enough), and the line says so."""
    table = _table(s32={"3": {"a": 2}, "4": {"a": 1}, "5": {"a": 0}},
                   s48={"3": {"a": 3}, "4": {"a": 2}, "5": {"a": 2}},
                   unfiltered={"32": {"4": {"a": 2}, "5": {"a": 0}}})
    cfg = configure(None).replace(where="test", camera={"resolution": 32})
    assert choose_events(cfg, table)["events"] == 4
    raw = cfg.replace(where="test", render={"walk_filter_px": 0})
    assert choose_events(raw, table)["events"] == 5
    one = cfg.replace(where="test", render={"walk_filter_px": 1})
    got = choose_events(one, table)
    assert got["events"] == 5 and got["scene"] is None and "walk filter 1 px" in got["why"]
    assert "did not render the walk filter 1 px" in transport_words(one, table)
    assert "a 2 caps beyond" in transport_words(raw.replace(
        where="test", render={"mirror_scatters": 4}), table)


def test_a_scene_off_the_ladder_gets_the_most_any_ladder_scene_needed():
    """A mesh scene of stainless steel is not among the board's materials, and a board on
    a rougher mirror (α 0.3) is not on the ladder's device: both get max over the table's scenes and
    sizes of what each needed (by hand: 4, 3 and 5 at 32², 96², 48²) = 5."""
    steel = configure(os.path.join(ROOT, "scenes", "suite", "scratched_part.toml"))
    assert scene_materials(steel) == ("stainless_steel",)
    got = choose_events(steel, TABLE)
    assert got["events"] == 5 and got["scene"] is None and "stainless_steel" in got["why"]
    rough = configure(None).replace(where="test", optics={"mirror_alpha": 0.3})
    assert choose_events(rough, TABLE)["scene"] is None
    only96 = _table(s96={"3": {"a": 0}, "4": {"a": 0}})
    assert choose_events(steel, only96)["events"] == 3


def test_auto_is_resolved_by_every_command_and_recorded(capsys):
    """The shipped table: the built-in board at 96² is within the bound at 3 events (the
    ladder: no cap beyond), so "auto" renders 3 and the console says why; DemoSettings
    resolves it too where a caller skipped resolve_rung; bad values are refused."""
    cfg = configure(None, rung="device").replace(
        where="test", render={"mirror_scatters": "auto"})
    out, _ = resolve_rung(cfg)
    err = capsys.readouterr().err
    assert out.render.mirror_scatters == 3
    assert "mirror_scatters: 3 (auto: the transport ladder's pcb at 96²" in err
    assert "transport: 3 scattering events" in err
    assert DemoSettings.from_scene(cfg).mirror_scatters == 3
    # the default, 4, is more than the ladder needs at 96², and the line says so
    assert "3 would be enough here" in transport_words(configure(None, rung="device"))
    for bad in ("many", 0, 9, 2.5, True):
        with pytest.raises(ConfigError, match=r'mirror_scatters.*\[1, 8\] or "auto"'):
            configure(None).replace(where="test", render={"mirror_scatters": bad})


def test_the_shipped_table_is_the_ladder_results_reduced(tmp_path):
    """catadioptric/pipeline/data/transport_ladder.json is what `python -m
    benchmarks.transport_ladder --table benchmarks/results/transport_ladder.json` writes
    (so the commands decide on the ladder's last results), and a bad file is refused."""
    from benchmarks.transport_ladder import scene_facts
    with open(os.path.join(ROOT, "benchmarks", "results", "transport_ladder.json")) as f:
        ladder = json.load(f)
    want = ladder_table(ladder, {n: scene_facts(n) for n in ladder["scenes"]})
    assert read_transport_table() == json.loads(json.dumps(want))
    bad = tmp_path / "bad.json"
    bad.write_text('{"scenes": {"x": {}}}')
    with pytest.raises(InputError, match="not a transport table"):
        read_transport_table(str(bad))
    with pytest.raises(InputError, match="not found"):
        read_transport_table(str(tmp_path / "none.json"))
