"""The application's steps, in the order data flows — scene → series → features →
evaluation. Each computes and returns results; files and figures are written by
:mod:`.outputs` and :mod:`.figures`, and the commands (:mod:`.demo_cmd`, :mod:`.report_cmd`,
:mod:`.render_cmd`, :mod:`.fit_cmd`) are short compositions of these steps.
"""
from __future__ import annotations

import contextlib
import dataclasses
import time

import numpy as np

# features (scikit-learn) is imported where it is used: `render` and `info` never need it
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from catadioptric.features import FDA, PCA
from catadioptric.simulator.errors import InputError
from catadioptric.simulator.optics.geometry import DeviceGeometry
from catadioptric.simulator.optics.patterns import BasisPatterns, uniform_pattern

from .config import ConfigError, RenderSettings, SceneConfig
from .renderers import Renderers


class Timings(dict):
    """Seconds per named stage."""

    @contextlib.contextmanager
    def stage(self, name):
        t0 = time.perf_counter()
        yield
        self[name] = round(self.get(name, 0.0) + time.perf_counter() - t0, 3)


# ---------------------------------------------------------------------------------------
# 1. the scene
# ---------------------------------------------------------------------------------------
@dataclasses.dataclass
class Setup:
    """A scene ready to render: configuration, device, basis, object, Mitsuba scene and the
    ground-truth labels from what the camera sees."""

    cfg: SceneConfig
    rung: str
    geometry: DeviceGeometry
    basis: BasisPatterns
    obj: object  # scenes: PCB, GerberBoard or MeshObjects
    scene: object  # catadioptric.simulator.rendering.scene.DistantScene or DeviceScene
    labels: np.ndarray  # (H, W) int8: class, MIXED (-1) or BACKGROUND (-2)
    #: labelled shape id → camera rays (label_supersample² per pixel) that hit it first
    seen: dict = dataclasses.field(default_factory=dict)

    @property
    def classes(self) -> tuple:
        return tuple(self.obj.classes)

    @property
    def mask(self) -> np.ndarray:
        """Scored pixels (flattened): a single class, neither mixed nor background."""
        return self.labels.ravel() >= 0

    @property
    def y(self) -> np.ndarray:
        return self.labels.ravel()[self.mask].astype(int)

    @property
    def resolution(self) -> int:
        return self.scene.resolution

    def pixel_counts(self) -> dict:
        lab = self.labels.ravel()
        return {"scored": int(self.mask.sum()), "mixed": int((lab == -1).sum()),
                "background": int((lab == -2).sum()),
                "per_class": {c: int((lab == k).sum()) for k, c in enumerate(self.classes)}}

    def describe(self) -> dict:
        return {"rung": self.rung, "device": self.geometry.to_dict(),
                "basis": self.basis.to_dict(), "scene": self.scene.describe(),
                "object": self.obj.describe(), "classes": list(self.classes),
                "pixels": self.pixel_counts(), "description": self.cfg.description}


def basis_of(cfg: SceneConfig, geometry: DeviceGeometry | None = None) -> BasisPatterns:
    """The basis of a validated configuration (m caps of δ over the device's band): cheap,
    so that patterns can be checked against it before the scene is built. ``geometry``:
    the configuration's device, when the caller has it."""
    return cfg.basis.patterns(geometry or cfg.device)


def build_setup(cfg: SceneConfig, *, rung: str | None = None, obj=None) -> Setup:
    """The scene of a validated configuration on ``rung`` (default: the file's
    ``[render] rung``, resolved: ``auto`` is the commands' to resolve, with
    :func:`catadioptric.rung.resolve_rung`). ``local`` is the distant scene rendered without
    shadow rays. ``obj``: another instance of the object (e.g. a second
    board) instead of the file's."""
    from catadioptric.scenes import build_object
    from catadioptric.simulator.rendering.scene import DeviceScene, DistantScene

    rung = rung or cfg.render.rung
    if rung == "auto":
        raise ConfigError("[render] rung = auto: resolve it first "
                          "(catadioptric.rung.resolve_rung), or pass rung=")
    geometry = cfg.device
    basis = basis_of(cfg, geometry)
    obj = obj if obj is not None else build_object(cfg.object)
    projector = None if cfg.projector.is_ideal else cfg.projector
    c, r = cfg.camera, cfg.render
    shapes = obj.mitsuba_shapes()
    if rung in ("device", "collimated"):
        scene = DeviceScene(shapes, basis, geometry=geometry, optics=cfg.optics, rung=rung,
                            resolution=c.resolution, field_mm=c.field_mm,
                            max_depth=r.max_depth, projector=projector)
    elif rung in ("distant", "local"):
        scene = DistantScene(shapes, basis, resolution=c.resolution, field_mm=c.field_mm,
                             envmap_width=r.envmap_width, max_depth=r.max_depth,
                             projector=projector)
    else:
        raise ConfigError(f"unknown rung {rung!r}; expected distant, local, collimated or "
                          "device")
    seen = check_in_view(scene, obj, cfg)
    labels = scene.pixel_labels(obj.shape_labels(), r.label_supersample)
    return Setup(cfg, rung, geometry, basis, obj, scene, labels, seen)


def object_specs(obj) -> dict:
    """Shape id → the scene file's entry of a mesh object (with ``mesh_file``, its file's
    name); empty for the built-in boards."""
    import os
    return {o.get("name"): {**o, "mesh_file": os.path.basename(str(o["mesh"]))
                            if o.get("mesh") else None}
            for o in obj.describe().get("objects", [])}


def check_in_view(scene, obj, cfg: SceneConfig) -> dict:
    """Every labelled object must be seen by the camera: refused before anything renders,
    by name, with the field's extent. Returns ``{shape id: camera rays that hit it}``."""
    hits = scene.shape_hits(list(obj.shape_labels()), cfg.render.label_supersample)
    unseen = [k for k, n in hits.items() if n == 0]
    if unseen:
        spec = object_specs(obj)

        def name(k):
            o = spec.get(k, {})
            what = [o["mesh_file"]] if o.get("mesh_file") else []
            what += [f"label {o['label']!r}"] if o.get("label") else []
            return repr(k) + (f" ({', '.join(what)})" if what else "")
        h = 0.5 * cfg.camera.field_mm
        raise ConfigError(
            f"object(s) {', '.join(name(k) for k in unseen)} not seen by the camera: outside "
            f"the field of view, x, y in [{-h:g}, {h:g}] mm around F ([camera] field_mm = "
            f"{cfg.camera.field_mm:g}), or hidden behind another object")
    return hits


def check_classes(setup: Setup, *, minimum: int = 2) -> None:
    """Every labelled class must be seen in the image, and at least ``minimum`` classes."""
    counts = setup.pixel_counts()["per_class"]
    unseen = [c for c, n in counts.items() if n == 0]
    if unseen:
        raise ConfigError(f"class(es) {unseen} cover no scored pixel: the object is outside "
                          f"the field of view ({setup.cfg.camera.field_mm} mm) or smaller "
                          "than a pixel")
    if len(counts) < minimum:
        raise ConfigError(f"the scene has {len(counts)} labelled class(es); at least "
                          f"{minimum} are needed")


# ---------------------------------------------------------------------------------------
# 2. renderers and the series
# ---------------------------------------------------------------------------------------
#: The render settings a study reads from the scene file's ``[render]`` section.
RENDER_KEYS = ("spp", "series_spp", "emitter_samples", "optical_spp", "optical_emitter_samples",
               "mirror_scatters")
_R = RenderSettings()


@dataclasses.dataclass(frozen=True)
class DemoSettings:
    """What the demo and report render and fit. The sample counts are the scene file's
    ``[render]`` keys (:class:`catadioptric.config.RenderSettings`; :meth:`from_scene`), the rest
    the study's own."""

    spp: int = _R.spp  # per-pattern renders: the uniform image
    series_spp: int = _R.series_spp  # the one-pass basis series (two seeds of half each)
    emitter_samples: int = _R.emitter_samples  # uniform image: light samples per sample
    #: the broad ± patterns: two seeds of optical_spp/2 camera samples, each with
    #: optical_emitter_samples light samples. Few light samples over many camera samples: on
    #: the distant rung ``direct`` unrolls its light samples into one kernel (128 → 56 000
    #: operations, traced and generated anew for every pattern), and the pixel footprint
    #: needs camera samples too. Measured on the default board at 32² (Intel Xeon 2.0 GHz,
    #: 2 cores, per ± pattern): light × camera samples 128 × 32 → noise 1.53 % in 2.0 s,
    #: 8 × 128 → 1.48 % in 0.31 s.
    optical_spp: int = _R.optical_spp
    optical_emitter_samples: int = _R.optical_emitter_samples
    fda_shrinkage: float = 0.3
    pca_components: int = 3
    n_splits: int = 10
    seed: int = 1
    #: device rung: scattering events the camera-side renders follow (the light tracer
    #: follows optics.mirror_bounces, 3); the third adds ≤ 0.6 % of the light at α = 0.2 but
    #: doubles the variance of the camera-side estimate
    mirror_scatters: int = _R.mirror_scatters

    @classmethod
    def from_scene(cls, cfg: SceneConfig, **overrides) -> "DemoSettings":
        """The settings of a validated configuration: its ``[render]`` sample counts, then
        ``overrides`` (plain values; None leaves a key as the file has it)."""
        given = {k: v for k, v in overrides.items() if v is not None}
        kw = {k: getattr(cfg.render, k) for k in RENDER_KEYS}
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


# ---------------------------------------------------------------------------------------
# 3. features and their optical check
# ---------------------------------------------------------------------------------------
@dataclasses.dataclass
class Patterns:
    fda: FDA
    pca: PCA
    fda_pairs: list
    pca_pairs: list

    @property
    def pairs(self) -> list:
        return self.fda_pairs + self.pca_pairs


def fit_patterns(X, y, basis: BasisPatterns, s: DemoSettings) -> Patterns:
    """FDA (c − 1 discriminants) and PCA (``pca_components``) on the scored pixels, each
    loading split into a ± pattern pair (eqs. 14–16)."""
    from catadioptric.features import FDA, PCA
    from catadioptric.features.optical import pattern_pairs
    fda = FDA(shrinkage=s.fda_shrinkage).fit(X, y)
    pca = PCA(n_components=min(s.pca_components, X.shape[1])).fit(X)
    return Patterns(fda, pca, pattern_pairs(fda.loadings_, basis, prefix="fda_"),
                    pattern_pairs(pca.loadings_, basis, prefix="pca_"))


def render_optical(rr: Renderers, pairs, progress=None):
    """Optical score images of every pair from two independent renders: (l, H, W) each."""
    from catadioptric.features.optical import optical_scores
    s = rr.settings
    ra, rb = rr.pattern_pair(s.optical_spp, s.optical_emitter_samples)
    oa = optical_scores(pairs, ra, progress=progress)
    ob = optical_scores(pairs, rb, progress=progress)
    return oa, ob, ra.describe()


def compare_optical(pairs, opt_a, opt_b, series: Series, loadings: dict, mask) -> dict:
    """Per feature, optical vs image-space scores with the noise-derived bound
    (:func:`catadioptric.features.optical.optical_check`). ``loadings``: pair name → w (m,)."""
    from catadioptric.features.optical import optical_check
    out = {}
    ga, gb = Series.matrix(series.a), Series.matrix(series.b)
    shape = opt_a.shape[1:]
    for k, pair in enumerate(pairs):
        w = loadings[pair.name]
        da, db = (ga @ w).reshape(shape), (gb @ w).reshape(shape)
        r = optical_check(opt_a[k], opt_b[k], da, db, mask.reshape(shape))
        out[pair.name] = {key: (round(v, 5) if isinstance(v, float) else v)
                          for key, v in r.items()}
    return out


#: The design the demo checks optically: the report's budget study's 2-capture design (its
#: camera: full well 10⁴ e⁻, read noise 8 e⁻, 12-bit ADC, 60 t_FW; the budget studies'
#: 8-bit projector linearised for γ 2.2; R_ref the 99th percentile of the uniform image).
DESIGN_CHECK = {"captures": 2, "full_well": 1e4, "read_noise": 8.0, "adc_bits": 12,
                "budget": 60.0}


def check_design(X, y, uniform_scored, setup: Setup, s: DemoSettings) -> tuple[dict, dict]:
    """The weights file (:func:`catadioptric.inspection.design_weights`) of the design of
    :data:`DESIGN_CHECK` on the scored pixels, and its digital evaluation: the budget
    study's protocol (:func:`catadioptric.features.budget.budget_accuracy`: designed on the
    training folds, captured at the budget from G·p) — the same design and the same numbers
    as the report's budget study gives for it."""
    from catadioptric.features.budget import PROJECTOR, budget_accuracy
    from catadioptric.simulator.capture.budget import Sensor

    from .inspection import design_weights
    c = DESIGN_CHECK
    sensor = Sensor(full_well=c["full_well"], read_noise=c["read_noise"],
                    adc_bits=c["adc_bits"])
    r_ref = float(np.percentile(uniform_scored, 99))
    src = "the demo's design check (the report's budget study's camera and projector)"
    info = design_weights(X, y, setup.basis, captures=c["captures"], sensor=sensor,
                          budget=c["budget"], r_ref=r_ref, projector=PROJECTOR, seed=s.seed,
                          classes=list(setup.classes),
                          sources={"sensor": src, "projector": src},
                          r_ref_is="99th percentile of the scored pixels under uniform "
                                   "light (the budget studies')")[1]
    if "classifier" not in info:  # a dark capture: nothing to project, nothing to check
        return None, None
    # folds capped by the smallest class (a tiny test scene), as the fit's report caps them
    folds = int(min(s.n_splits, np.bincount(np.unique(y, return_inverse=True)[1]).min()))
    if folds < 2:
        raise InputError("the design check needs two pixels of every class")
    evaluation = budget_accuracy(X, y, uniform_scored, "design", captures=c["captures"],
                                 sensor=sensor, budget=c["budget"], r_ref=r_ref,
                                 projector=PROJECTOR, n_splits=folds, seed=s.seed)
    return info, {**evaluation, "folds": folds}


def render_design(rr: Renderers, info: dict, progress=None):
    """A design's captures (each row as it is, through the device) from two independent
    renders at the ± patterns' samples: (k, H, W) each, and the renderer's description."""
    from catadioptric.simulator.optics.patterns import Pattern

    from .inspection import file_plan
    s = rr.settings
    P, _, names = file_plan(info, rr.setup.basis)
    pats = [Pattern(n, P[:, j]) for j, n in enumerate(names)]
    ra, rb = rr.pattern_pair(s.optical_spp, s.optical_emitter_samples)
    return ra.render(pats, progress=progress), rb.render(pats, progress=progress), ra.describe()


#: The optical check of a design passes when McNemar's exact test does not reject, at this
#: level, that the k-means accuracies through the device and from G·p (at the same noise,
#: on the same pixels) agree: two-sided, 5 % (a bound of 1 SE would fail a third of the
#: agreeing seeds; a normal 2-SE bound is loose for the few discordant pixels seen here).
P_DESIGN = 0.05


def compare_design(info: dict, opt_a, opt_b, series: Series, setup: Setup, *,
                   evaluation: dict, seed: int) -> dict:
    """The optical check of a design.

    Per capture: rendered through the device twice (``opt_a``, ``opt_b``: each projector
    image, per pattern), each render captured with its own noise by the capture model the
    file records, against G·p of the two halves of the series captured the same way, within
    the noise-derived bound of :func:`catadioptric.features.optical.optical_check`.

    Accuracy of the recorded classifiers (no refitting), optical against digital at the
    same noise: the optical captures are the renders' mean plus the series halves'
    half-difference, the digital ones G·p of the series' mean plus the renders'
    half-difference — each is the truth plus one draw of both Monte Carlo noises (the
    half-difference of two independent renders of equal samples has the noise of their
    mean), then captured at the budget. The check passes when every capture is within its
    bound and McNemar's exact test on the pixels one path classifies right and the other
    wrong does not reject their agreement at :data:`P_DESIGN` (k-means, the paper's
    protocol).
    Beside it: the optical captures alone (the renders' mean, captured) against the design's
    cross-validated ``evaluation`` (G·p of the series, whose noise may be lower than the
    renders' at their samples), and G·p of the series captured once more."""
    from scipy.stats import binomtest

    from catadioptric.features.design import shown
    from catadioptric.features.optical import optical_check

    from .inspection import classify, file_plan
    from .outputs import se
    from .pattern_files import replay_capture_model
    P, M, names = file_plan(info, setup.basis)
    cameras, projector, used = replay_capture_model(info, names, {})
    S = shown(P, projector)
    rng = np.random.default_rng([seed, 0x0D7C])
    shape = opt_a.shape[1:]
    mask = setup.mask.reshape(shape)

    def cap(img, n):
        return cameras[n].capture(np.clip(img, 0.0, None), rng).astype(np.float64)
    dig = [[np.tensordot(S[:, j], half, axes=1) for half in (series.a, series.b)]
           for j in range(len(names))]
    captures = {}
    for j, n in enumerate(names):
        r = optical_check(cap(opt_a[j], n), cap(opt_b[j], n), cap(dig[j][0], n),
                          cap(dig[j][1], n), mask)
        captures[n] = {k: (round(v, 5) if isinstance(v, float) else v) for k, v in r.items()}

    y = setup.y

    def accuracy_of(images):
        C = np.stack([cap(img, n) for img, n in zip(images, names)])
        Z = np.stack([f[mask] for f in np.tensordot(M.T, C, axes=1)], 1)
        return classify(info, Z, y, list(setup.classes))
    half = [(0.5 * (a + b), 0.5 * (a - b)) for a, b in zip(opt_a, opt_b)]
    dhalf = [(0.5 * (a + b), 0.5 * (a - b)) for a, b in dig]
    matched_opt = accuracy_of([o + dd for (o, _), (_, dd) in zip(half, dhalf)])
    matched_dig = accuracy_of([d + od for (_, od), (d, _) in zip(half, dhalf)])
    optical = accuracy_of([o for o, _ in half])
    digital = accuracy_of([d for d, _ in dhalf])
    n = optical["pixels"]
    accuracy = {}
    for clf in optical["accuracy"]:
        mo, md = matched_opt["accuracy"][clf], matched_dig["accuracy"][clf]
        ev = float(evaluation[clf])
        a = optical["accuracy"][clf]
        # the two on the same pixels: the difference's SE from the pixels one path gets
        # right and the other wrong (McNemar), not the binomial SE of either
        ro = matched_opt["predictions"][clf] == y
        rd = matched_dig["predictions"][clf] == y
        b, c = int(np.sum(ro & ~rd)), int(np.sum(~ro & rd))
        diff = (b - c) / n
        se_diff = float(np.sqrt(max(b + c - (b - c) ** 2 / n, 0.0))) / n
        # McNemar's exact test: under agreement each discordant pixel is as likely either way
        p = 1.0 if b + c == 0 else float(binomtest(b, b + c, 0.5).pvalue)
        accuracy[clf] = {
            "matched": {"optical": mo, "digital": md, "difference": round(diff, 5),
                        "difference_se": round(se_diff, 5),
                        "only_optical_right": b, "only_digital_right": c,
                        "p_value": round(p, 4), "agree": bool(p >= P_DESIGN)},
            "optical": a, "digital": digital["accuracy"][clf],
            "evaluation": {"value": round(ev, 4), "se": round(se(ev, n), 4)},
            "within_1_se": bool(abs(a["value"] - ev) <= se(ev, n))}
    return {"captures": captures, "accuracy": accuracy, "recall_optical": optical["recall"],
            "pixels": n, "capture_model": used,
            "passed": bool(all(c["passed"] for c in captures.values())
                           and accuracy["kmeans"]["matched"]["agree"]),
            "protocol": ("each capture rendered twice through the device (per pattern, the ± "
                         "patterns' samples), each render and each half of the series "
                         "captured with its own noise by the recorded capture model; "
                         "accuracy: the recorded classifiers (no refitting), optical against "
                         "digital at the same Monte Carlo noise on the same pixels ('matched': "
                         f"McNemar's exact test at {P_DESIGN:g}; k-means decides), and the "
                         "optical captures against the design's "
                         "cross-validated evaluation ('evaluation', ± its binomial SE)")}


# ---------------------------------------------------------------------------------------
# 4. evaluation
# ---------------------------------------------------------------------------------------
def image_counts(pairs) -> list[int]:
    """Captured images for the first l features, l = 1..len(pairs) (a ± pair counts two)."""
    return [int(v) for v in np.cumsum([p.n_images for p in pairs])]


def demo_accuracy(X, y, uniform_scored, patterns: Patterns, s: DemoSettings) -> dict:
    """k-means accuracy (k = classes) by cross-validation, patterns fitted on the training
    folds only; keys are numbers of captured images."""
    from catadioptric.features import FDA, PCA
    from catadioptric.features.evaluation import cross_validated_accuracy, cross_validated_curve
    cv = dict(n_splits=s.n_splits, seed=s.seed)
    c = np.unique(y).size
    acc = {"uniform": {"1": cross_validated_accuracy(uniform_scored[:, None], y,
                                                     lambda A, b: (lambda Z: Z), **cv)}}
    levels = list(range(1, c))
    curve = cross_validated_curve(
        X, y, lambda A, b: (lambda Z, l, f=FDA(shrinkage=s.fda_shrinkage).fit(A, b):
                            f.transform(Z)[:, :l]), levels, **cv)
    acc["fda"] = {str(n): curve[l] for l, n in zip(levels, image_counts(patterns.fda_pairs))}
    lp = list(range(1, patterns.pca.loadings_.shape[1] + 1))
    curve = cross_validated_curve(
        X, y, lambda A, b: (lambda Z, l, p=PCA(n_components=len(lp)).fit(A):
                            p.transform(Z)[:, :l]), lp, **cv)
    acc["pca"] = {str(n): curve[l] for l, n in zip(lp, image_counts(patterns.pca_pairs))}
    acc["basis_all"] = {str(X.shape[1]): cross_validated_accuracy(
        X, y, lambda A, b: (lambda Z: Z), **cv)}
    return {k: {n: round(a, 4) for n, a in v.items()} for k, v in acc.items()}


def method_accuracies(X, y, uniform_scored, *, shrinkage: float, n_splits: int,
                      seed: int) -> dict:
    """Cross-validated k-means accuracy of uniform light, FDA (all c − 1 discriminants),
    PCA (3 components) and the first 4 forward-selected basis images: the short list the
    stability map (f) and the sweeps' ``accuracy_*`` objectives use."""
    from catadioptric.features import FDA, PCA
    from catadioptric.features.evaluation import cross_validated_accuracy
    from catadioptric.features.selection import ForwardSelection
    cv = dict(n_splits=n_splits, seed=seed)
    m = X.shape[1]
    return {
        "uniform": cross_validated_accuracy(uniform_scored[:, None], y,
                                            lambda A, b: (lambda Z: Z), **cv),
        "fda": cross_validated_accuracy(
            X, y, lambda A, b: FDA(shrinkage=shrinkage).fit(A, b).transform, **cv),
        "pca_3": cross_validated_accuracy(
            X, y, lambda A, b: PCA(n_components=min(3, m)).fit(A).transform, **cv),
        "fs_4": cross_validated_accuracy(
            X, y, lambda A, b: ForwardSelection(n_features=min(4, m), max_pixels=600).fit(
                A, b).transform, **cv)}


def demo_recall(X, y, uniform_scored, classes, s: DemoSettings) -> dict:
    """Per-class recall of uniform light, of FDA (all c − 1 discriminants) and of the
    class-balanced FDA (every class weighs the same, for small classes), by the same
    cross-validation as :func:`demo_accuracy`: {method: {class name: recall}}."""
    from catadioptric.features import FDA
    from catadioptric.features.evaluation import cross_validated_recall
    cv = dict(n_splits=s.n_splits, seed=s.seed)

    def fda(weight):
        return lambda A, b: FDA(shrinkage=s.fda_shrinkage, class_weight=weight).fit(
            A, b).transform
    r = {"uniform": cross_validated_recall(uniform_scored[:, None], y,
                                           lambda A, b: (lambda Z: Z), **cv),
         "fda": cross_validated_recall(X, y, fda("size"), **cv),
         "fda_balanced": cross_validated_recall(X, y, fda("balanced"), **cv)}
    return {m: {classes[k]: round(v, 4) for k, v in rec.items()} for m, rec in r.items()}


def fda_segmentation(setup: Setup, fda_scores, seed: int) -> np.ndarray:
    """Labels per pixel (H, W) from k-means (one cluster per class, matched to the classes)
    on the FDA score images ``fda_scores`` (l, H, W), fitted on the scored pixels; the
    background keeps -2 and mixed pixels :data:`MIXED`."""
    from catadioptric.features.evaluation import KMeansClassifier
    from catadioptric.simulator.rendering.scene import MIXED
    mask = setup.mask.reshape(setup.labels.shape)
    feats = np.stack([f[mask] for f in fda_scores], 1)
    clf = KMeansClassifier(len(setup.classes), seed=seed).fit(feats, setup.y)
    pred = np.where(setup.labels == -2, -2, MIXED).astype(np.int8)
    pred[mask] = clf.predict(feats)
    return pred


def gap_to_distant(setup: Setup, series: Series, patterns: Patterns, s: DemoSettings) -> dict:
    """The device-rung series against a distant-rung series of the same object and pixels:
    per basis image and overall (relative RMS over the scored pixels), the FDA/PCA scores
    of the device loadings on both, and FDA accuracy with all discriminants on each rung."""
    from catadioptric.features import FDA
    from catadioptric.features.evaluation import cross_validated_accuracy
    dist = build_setup(setup.cfg, rung="distant", obj=setup.obj)
    # a quarter of the series' samples: the distant rung's noise there (≈ 1–3 % per image)
    # is small against the gap it measures (≈ 0.2–0.5 relative RMS)
    spp = max(2, s.series_spp // 4)
    Gd = Renderers(dist, s).series(s.seed, spp).render_basis()
    m = setup.mask
    a, b = series.G[m], Series.matrix(Gd)[m]
    y = setup.y
    per = np.sqrt(np.mean((a - b) ** 2, 0) / np.mean(b ** 2, 0))
    ratio = a.mean(0) / b.mean(0)
    # per pixel and image: |device − distant| / distant, robust to the glints off F (a point
    # x ≠ F sees the hole's edge at smaller θ than θ_min, and smooth metal there can mirror
    # it into the camera: light that the distant rung never provides)
    rel = np.abs(a - b) / np.maximum(b, 1e-3 * b.mean())
    rings = np.unique(setup.basis.theta)
    out = {"distant_spp": spp,
           "series_relative_rms": float(np.sqrt(np.mean((a - b) ** 2) / np.mean(b ** 2))),
           "per_basis_relative_rms": {"median": float(np.median(per)), "max": float(per.max())},
           "per_basis_mean_ratio": {"min": float(ratio.min()), "max": float(ratio.max()),
                                    "by_theta_deg": {f"{np.degrees(t):.1f}": float(
                                        ratio[setup.basis.theta == t].mean()) for t in rings}},
           "per_pixel_relative_difference": {
               "median": float(np.median(rel)), "p90": float(np.percentile(rel, 90)),
               "p99": float(np.percentile(rel, 99)),
               "by_class_median": {n: float(np.median(rel[y == k])) for k, n in
                                   enumerate(setup.classes)}}}
    for name, est in (("fda", patterns.fda), ("pca", patterns.pca)):
        sa, sb = a @ est.loadings_, b @ est.loadings_
        out[f"{name}_scores_relative_rms"] = [
            float(np.sqrt(np.mean((sa[:, k] - sb[:, k]) ** 2)) / sb[:, k].std())
            for k in range(sa.shape[1])]
    n_img = image_counts(patterns.fda_pairs)[-1]
    acc = cross_validated_accuracy(
        b, y, lambda X, yy: FDA(shrinkage=s.fda_shrinkage).fit(X, yy).transform,
        n_splits=s.n_splits, seed=s.seed)
    out["accuracy_fda_all"] = {"images": n_img, "distant": round(acc, 4)}
    return out
