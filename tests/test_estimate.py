"""The size estimate (:func:`catadioptric.pipeline.settings.estimate`) is calibrated on this
project's own measurements: the shipped rate table was written by
``python -m benchmarks.render_rates --install`` on a named machine, covers every shipped
scene, and its held-out renders (the largest size of each scene, not used in the fit) were
estimated within 2× of their measured wall-clock time. The estimate reads that table: its
value at a held-out point is the table's own estimate there. Timing a render here would
test this machine's speed, not the estimate, so no test does; the benchmark is the
measurement. ``docs/benchmarks.md`` is what ``benchmarks.docs`` writes from the JSON."""
import glob
import os

import pytest

from catadioptric.pipeline.settings import estimate, load_scene_config, render_rates

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SHIPPED = ["scenes/pcb.toml"] + sorted(
    os.path.relpath(p, ROOT) for p in glob.glob(os.path.join(ROOT, "scenes/suite/*.toml")))


def test_the_rate_table_was_measured_on_a_named_machine_for_every_shipped_scene():
    t = render_rates()
    assert t["machine"]["cpu"] and "unknown" not in t["machine"]["cpu"], t["machine"]
    assert t["created"] and t["command"].startswith("python -m benchmarks.render_rates")
    assert set(t["rates"]) == {"one_pass_device", "one_pass_distant", "per_pattern_device",
                               "per_pattern_distant"}
    held = t["held_out"]
    assert {h["scene"] for h in held if h["kind"] == "one_pass_device"} == set(SHIPPED)
    assert {h["kind"] for h in held} == set(t["rates"])


def test_held_out_renders_were_estimated_within_two_times():
    bad = [h for h in render_rates()["held_out"] if not 0.5 <= h["ratio"] <= 2.0]
    assert not bad, bad


@pytest.mark.parametrize("kind", ["one_pass_device", "one_pass_distant",
                                  "per_pattern_device", "per_pattern_distant"])
def test_the_estimate_reads_the_table(kind):
    """At each held-out point of ``kind`` the estimate gives the table's recorded estimate
    (to its rounding), from the scene file and the render's size alone."""
    for h in [h for h in render_rates()["held_out"] if h["kind"] == kind]:
        cfg = load_scene_config(os.path.join(ROOT, h["scene"])).replace(
            camera={"resolution": h["res"]})
        one_pass = kind.startswith("one_pass")
        got = estimate(cfg, images=h["images"], spp=h["spp"], one_pass=one_pass,
                       rung=kind.rsplit("_", 1)[1])
        assert got["seconds"] == pytest.approx(h["estimated_s"], abs=0.01), h


def test_the_old_constants_would_have_missed_by_more_than_two_times():
    """The oracle that the table matters: the constants it replaced (3·10⁶ and 1.6·10⁷
    samples/s, no fixed cost) put some held-out render outside 2×."""
    old = {"one_pass_device": 3e6, "one_pass_distant": 1.6e7, "per_pattern_device": 1e6,
           "per_pattern_distant": 2e7}
    ratios = []
    for h in render_rates()["held_out"]:
        cfg = load_scene_config(os.path.join(ROOT, h["scene"]))
        es = 1 if h["kind"].startswith("one_pass") else cfg.render.emitter_samples
        work = h["res"] ** 2 * h["spp"] * h["images"] * es
        ratios.append(work / old[h["kind"]] / h["measured_s"])
    assert max(ratios) > 2.0 or min(ratios) < 0.5, ratios



def test_the_benchmarks_page_is_written_from_the_json():
    from benchmarks.docs import page
    with open(os.path.join(ROOT, "docs", "benchmarks.md"), encoding="utf-8") as f:
        assert f.read() == page(), "docs/benchmarks.md is stale: python -m benchmarks.docs"
