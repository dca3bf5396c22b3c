"""The commands' default transport per cap, against references it shares no estimator with.

Per cap and class the bias b = mean(x)/mean(ref) − 1 of the class mean, with its SE from
two seeds per side over tiles of 8 × 8 px (``benchmarks/percap.py``: one degree of freedom
per tile; the walk filter's correlation across a tile's border allowed for); a cap is within
its bound where |b| ≤ max(2 %, 3 SE), the bound docs/device-rung.md states per cap.
"""
import numpy as np

from benchmarks.percap import bias
from catadioptric.pipeline.renderers import make_renderer
from catadioptric.pipeline.request import configure
from catadioptric.pipeline.series import DemoSettings
from catadioptric.pipeline.setup import build_setup
from catadioptric.simulator.optics.patterns import basis_series

#: caps no other test uses: a middle-ring (θ 62°) and an outer-ring (81°) cap, where the old
#: default (2 events, the walk on the mirror) missed silver most
CAPS = [27, 45]


def test_the_default_series_against_the_light_tracer_per_cap():
    """The independent check that opened issue 35, smaller: the commands' default series
    (``render --patterns basis:60``'s transport: 4 events, the walk through the objects, its
    pass filtered) of the default board at 32² against the light tracer (``ptracer``, 5
    scattering events after the lens; the board's normal-mapped BSDFs through ``adjoint``),
    caps 27 and 45, two seeds each side: every class within max(2 %, 3 SE) (measured: silver
    +2.3 % ± 1.7 % and +0.3 % ± 2.1 %, gold −0.8 % ± 0.5 % and +0.4 % ± 1.0 %, substrate
    within 0.1 %; before the light tracer's adjoint, substrate and gold to 0.7 %). The old
    default (2 events, the walk on the mirror), rendered the same way, is beyond it for
    silver on cap 27 (measured −5.9 % ± 0.7 %), so the test tells the transports apart.
    About 20 s on 2 cores."""
    cfg = configure(None, rung="device", res=32)
    settings = DemoSettings.from_scene(cfg)
    assert (settings.mirror_scatters, settings.object_interreflection,
            settings.walk_filter_px) == (4, True, 2)  # what the commands render
    setup = build_setup(cfg)
    old = DemoSettings.from_scene(cfg.replace(where="test", render={
        "mirror_scatters": 2, "object_interreflection": False, "walk_filter_px": 0}))
    series, old_series = ([make_renderer(setup, s, method="one-pass", seed=seed, spp=512)
                           .render_basis()[CAPS] for seed in (1, 2)]
                          for s in (settings, old))
    tracer = build_setup(cfg.replace(where="test", optics={"mirror_bounces": 5}))
    patterns = [basis_series(setup.basis)[j] for j in CAPS]
    light = [np.asarray(make_renderer(tracer, settings, method="light-tracer", seed=seed,
                                      spp=8192, emitter_samples=1).render(patterns))
             for seed in (3, 4)]
    per = bias(series, light, setup.labels, setup.classes,
               x_filter_px=settings.walk_filter_px)
    assert set(per) == set(setup.classes)
    for name, v in per.items():
        assert not v["caps_beyond"], (name, v["bias"], v["se"])
    silver = bias(old_series, light, setup.labels, setup.classes)["silver"]
    assert silver["bias"][0] < -0.02 and 0 in silver["caps_beyond"], silver


def test_the_default_series_is_within_its_bound_on_every_cap():
    """Every cap of every class of the default board at 32²: the commands' default series
    (two seeds, spp 512) against the reference converged in events (7 events, the walk
    through the objects, unfiltered, spp 2048, two seeds): |b| ≤ max(2 %, 4 SE). 4 SE, not
    the 3 SE the docs' tables count: this is 180 comparisons at once, each SE from 10–16
    tiles, and a 3-SE bound is exceeded by chance on 1–3 of silver's caps per pair of
    seeds, a different cap each time (three independent pairs, docs/device-rung.md); with 4
    SE one cap in 300 is expected to be. The old default (2 events, the walk on the
    mirror) is beyond on most of silver's caps (measured 56 of 60, to −12 %) and on the
    substrate's outer ring: the test tells the transports apart."""
    from catadioptric.simulator.rendering.render import OnePassRenderer
    cfg = configure(None, rung="device", res=32)
    settings = DemoSettings.from_scene(cfg)
    setup = build_setup(cfg)
    labels = setup.labels
    series = [make_renderer(setup, settings, method="one-pass", seed=s, spp=512)
              .render_basis() for s in (1, 2)]
    ref = [OnePassRenderer(setup.scene, spp=2048, seed=s, mirror_scatters=7,
                           object_interreflection=True).render_basis() for s in (11, 12)]
    old = [OnePassRenderer(setup.scene, spp=512, seed=s, mirror_scatters=2).render_basis()
           for s in (1, 2)]
    per = bias(series, ref, labels, setup.classes, n_se=4, x_filter_px=settings.walk_filter_px)
    assert set(per) == set(setup.classes)
    for name, v in per.items():
        assert not v["caps_beyond"], (name, [(j, v["bias"][j], v["se"][j])
                                             for j in v["caps_beyond"]])
    silver = bias(old, ref, labels, setup.classes, n_se=4)["silver"]
    assert len(silver["caps_beyond"]) >= 40, silver
