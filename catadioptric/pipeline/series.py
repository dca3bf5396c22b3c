"""The render settings of a study (:class:`DemoSettings`) and the illumination series under
the basis patterns (:class:`Series`), rendered by the renderer factory."""
from __future__ import annotations

import dataclasses

import numpy as np

from catadioptric.simulator.optics.patterns import uniform_pattern

from catadioptric.pipeline.renderers import Renderers
from catadioptric.pipeline.settings import ConfigError, RenderSettings, SceneConfig


#: The render settings a study reads from the scene file's ``[render]`` section.
RENDER_KEYS = ("spp", "series_spp", "emitter_samples", "optical_spp", "optical_emitter_samples",
               "mirror_scatters", "object_interreflection", "walk_filter_px")
_R = RenderSettings()


@dataclasses.dataclass(frozen=True)
class DemoSettings:
    """What the demo and report render and fit. The sample counts are the scene file's
    ``[render]`` keys (:class:`catadioptric.pipeline.settings.RenderSettings`; :meth:`from_scene`), the rest
    the study's own."""

    spp: int = _R.spp  # per-pattern renders: the uniform image
    series_spp: int = _R.series_spp  # the one-pass basis series (two seeds of half each)
    emitter_samples: int = _R.emitter_samples  # uniform image: light samples per sample
    #: the broad ± patterns: two seeds of optical_spp/2 camera samples, each with
    #: optical_emitter_samples light samples. Few light samples over many camera samples: on
    #: the distant rung ``direct`` unrolls its light samples into one kernel (128 → 56 000
    #: operations, traced and generated anew for every pattern), and the pixel footprint
    #: needs camera samples too: at equal noise few light samples take a fraction of the
    #: time (docs/benchmarks.md, "Measurements behind the code's defaults").
    optical_spp: int = _R.optical_spp
    optical_emitter_samples: int = _R.optical_emitter_samples
    fda_shrinkage: float = 0.3
    pca_components: int = 3
    n_splits: int = 10
    seed: int = 1
    #: device rung: scattering events the camera-side renders follow (the light tracer
    #: follows optics.mirror_bounces, 3; RenderSettings says what each adds)
    mirror_scatters: int = _R.mirror_scatters
    #: device rung: the walk through the objects too (the full transport with 3 events)
    object_interreflection: bool = _R.object_interreflection
    #: device rung, one-pass series: the walk's pass filtered within each class [px]
    walk_filter_px: int = _R.walk_filter_px

    @classmethod
    def from_scene(cls, cfg: SceneConfig, **overrides) -> "DemoSettings":
        """The settings of a validated configuration: its ``[render]`` sample counts, then
        ``overrides`` (plain values; None leaves a key as the file has it)."""
        given = {k: v for k, v in overrides.items() if v is not None}
        kw = {k: getattr(cfg.render, k) for k in RENDER_KEYS}
        if kw["mirror_scatters"] == "auto":  # commands resolve it first (resolve_rung)
            from catadioptric.pipeline.transport import choose_events
            kw["mirror_scatters"] = choose_events(cfg)["events"]
        return cls(**{**kw, **given})

    @staticmethod
    def sources(cfg: SceneConfig, **overrides) -> dict:
        """Per ``[render]`` sample count, where its value came from (flag, scene file,
        default)."""
        return {k: "flag" if overrides.get(k) is not None else cfg.source("render", k)
                for k in RENDER_KEYS}

    def __post_init__(self):
        for name in ("spp", "series_spp", "emitter_samples", "optical_spp",
                     "optical_emitter_samples", "pca_components", "mirror_scatters"):
            # the series and the ± patterns are two renders of half the count each
            lo = 2 if name in ("series_spp", "optical_spp") else 1
            v = getattr(self, name)
            if not (isinstance(v, int) and not isinstance(v, bool) and v >= lo):
                why = " (two renders of half each)" if lo == 2 else ""
                raise ConfigError(f"{name} must be an integer >= {lo}{why}, got {v!r}")
        if not isinstance(self.object_interreflection, bool):
            raise ConfigError("object_interreflection must be true or false, got "
                              f"{self.object_interreflection!r}")
        if not (isinstance(self.n_splits, int) and self.n_splits >= 2):
            raise ConfigError(f"n_splits must be an integer >= 2, got {self.n_splits!r}")
        if not 0 <= self.fda_shrinkage <= 1:
            raise ConfigError(f"fda_shrinkage must be in [0, 1], got {self.fda_shrinkage!r}")


@dataclasses.dataclass
class Series:
    """The basis series of a setup from two independent half-spp renders (a and b): their
    mean is the series, their difference its noise (eq. 9: G = images as columns)."""

    a: np.ndarray  # (m, H, W)
    b: np.ndarray
    uniform: np.ndarray  # (H, W)
    describe: dict

    @property
    def images(self) -> np.ndarray:
        return 0.5 * (self.a + self.b)

    @staticmethod
    def matrix(images) -> np.ndarray:
        return images.reshape(images.shape[0], -1).T

    @property
    def G(self) -> np.ndarray:
        return self.matrix(self.images)


def render_series(rr: Renderers, progress=None) -> Series:
    """The uniform image and the basis series (two half-spp one-pass renders)."""
    s = rr.settings
    uni = rr.pattern(s.seed, s.emitter_samples)
    uniform = uni.render([uniform_pattern()])[0]
    if progress:
        progress(1)
    ra, rb = rr.series_pair(s.series_spp)
    a = ra.render_basis()
    if progress:
        progress(1)
    b = rb.render_basis()
    if progress:
        progress(1)
    return Series(a, b, uniform, {"uniform": uni.describe(), "series": ra.describe(),
                                  "series_second_seed": rb.seed,
                                  "series_note": f"two one-pass renders of spp {ra.spp} each"})
