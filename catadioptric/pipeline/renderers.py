"""The application's one renderer factory (:func:`make_renderer`: every command's renders
come from here) and the pairs of independent renders whose difference is their noise
(:class:`Renderers`), for a setup (:class:`catadioptric.pipeline.setup.Setup`) at its settings
(:class:`catadioptric.pipeline.series.DemoSettings`)."""
from __future__ import annotations

import dataclasses

from catadioptric.pipeline.settings import ConfigError

# the setup and the settings are pipeline.setup's Setup and pipeline.series' DemoSettings
# (named, not imported: pipeline.series imports this module)


#: What :func:`make_renderer` builds: one renderer per pattern, the basis series in one pass,
#: or the light tracer (``ptracer``, full transport).
METHODS = ("per-pattern", "one-pass", "light-tracer")
#: The second of two independent renders is seeded ``seed + SECOND_SEED`` (far from the small
#: offsets ``seed + k`` the studies use for their other renders).
SECOND_SEED = 7919


def device_transport(settings, labels) -> dict:
    """The device rung's camera-side transport as renderer keywords: ``settings``'
    ``mirror_scatters`` events, the walk through the objects with ``object_interreflection``,
    and the walk's pass filtered within each class of ``labels`` over ``walk_filter_px``
    [px] where there is a walk (more than one event). The filter is the same in the series
    and in every per-pattern render: it is linear and the same for every pattern, so the ±
    patterns and captures stay G·w of the series."""
    s = settings
    transport = {"mirror_scatters": s.mirror_scatters,
                 "object_interreflection": s.object_interreflection}
    if s.walk_filter_px and s.mirror_scatters > 1:
        transport.update(walk_filter=s.walk_filter_px, labels=labels)
    return transport


def make_renderer(setup, settings, *, method: str = "per-pattern",
                  seed: int, spp: int | None = None, emitter_samples: int | None = None):
    """The application's one renderer factory (every command's renders come from here).

    ``per-pattern``: the device and collimated rungs' camera-side estimator
    (``settings.mirror_scatters`` scattering events, the walk through the objects with
    ``settings.object_interreflection``, the walk's pass filtered as the series' with
    ``settings.walk_filter_px``), on the distant rung ``direct`` (spp
    camera samples × emitter_samples light samples) or, for ``max_depth`` > 2, ``path``
    (spp × emitter_samples samples); ``one-pass``: every basis image in one pass (spp camera
    samples); ``light-tracer``: ``ptracer``, spp × emitter_samples light paths per pixel.
    ``spp`` and ``emitter_samples`` default to the settings' per-pattern counts."""
    from catadioptric.simulator.rendering.render import OnePassRenderer, Renderer
    if method not in METHODS:
        raise ValueError(f"method {method!r}: must be one of {', '.join(METHODS)}")
    s = settings
    spp = spp or s.spp
    es = emitter_samples or s.emitter_samples
    device = setup.rung in ("device", "collimated")
    transport = device_transport(s, setup.labels) if device else {}
    if method == "one-pass":
        return OnePassRenderer(setup.scene, spp=spp, seed=seed,
                               shadow_rays=setup.rung != "local", **transport)
    if method == "light-tracer":
        return Renderer(setup.scene, spp=spp * es, seed=seed)
    if device:
        return Renderer(setup.scene, spp=spp, seed=seed, emitter_samples=es,
                        method="camera_side", **transport)
    if setup.rung == "local":
        raise ConfigError("the local rung renders basis series (one pass) only")
    direct = setup.scene.max_depth == 2
    return Renderer(setup.scene, spp=spp * (1 if direct else es), seed=seed,
                    emitter_samples=es if direct else None)


@dataclasses.dataclass
class Renderers:
    """The renderers of a setup at its settings (:func:`make_renderer`): per pattern
    (``pattern(seed, emitter_samples, spp)``), the one-pass series (``series(seed, spp)``),
    and the two independent renders whose difference is their noise (``series_pair``,
    ``pattern_pair``: seeds s and s + :data:`SECOND_SEED`, or s + 1 and s + 2 for the ±
    patterns, half the samples each)."""

    setup: object  # catadioptric.pipeline.setup.Setup
    settings: object  # catadioptric.pipeline.series.DemoSettings

    def pattern(self, seed: int, emitter_samples: int, spp: int | None = None):
        return make_renderer(self.setup, self.settings, seed=seed, spp=spp,
                             emitter_samples=emitter_samples)

    def series(self, seed: int, spp: int):
        return make_renderer(self.setup, self.settings, method="one-pass", seed=seed, spp=spp)

    def series_pair(self, spp: int, seed: int | None = None) -> tuple:
        """Two one-pass renderers of ``spp``/2 camera samples each (at least 1)."""
        seed = self.settings.seed if seed is None else seed
        half = max(1, spp // 2)
        return self.series(seed, half), self.series(seed + SECOND_SEED, half)

    def pattern_pair(self, spp: int, emitter_samples: int, seed: int | None = None) -> tuple:
        """Two per-pattern renderers of ``spp``/2 camera samples each (seeds s + 1, s + 2)."""
        seed = self.settings.seed if seed is None else seed
        half = max(1, spp // 2)
        return tuple(self.pattern(seed + k, emitter_samples, spp=half) for k in (1, 2))
