"""Features learned from the series, projected as pattern pairs, rendered through the
device and compared with their image-space scores (the paper's Eq. 2–3); the same check
for designed captures under a camera model."""
from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import numpy as np

from catadioptric.simulator.errors import InputError
from catadioptric.simulator.optics.patterns import BasisPatterns

from catadioptric.pipeline.renderers import Renderers
from catadioptric.pipeline.series import DemoSettings, Series
from catadioptric.pipeline.setup import Setup

# features (scikit-learn) is imported where it is used: `render` and `info` never need it
if TYPE_CHECKING:
    from catadioptric.features import FDA, PCA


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
    """The weights file (:func:`catadioptric.pipeline.inspection.design_weights`) of the design of
    :data:`DESIGN_CHECK` on the scored pixels, and its digital evaluation: the budget
    study's protocol (:func:`catadioptric.features.budget.budget_accuracy`: designed on the
    training folds, captured at the budget from G·p) — the same design and the same numbers
    as the report's budget study gives for it."""
    from catadioptric.features.budget import PROJECTOR, budget_accuracy
    from catadioptric.simulator.capture.budget import Sensor

    from catadioptric.pipeline.inspection import design_weights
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

    from catadioptric.pipeline.inspection import file_plan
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

    from catadioptric.pipeline.inspection import classify, file_plan
    from catadioptric.output.results import se
    from catadioptric.pipeline.pattern_files import replay_capture_model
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
    # the renders' own noise in the features (the half-difference of two renders has the
    # noise of their mean) against the capture noise there (one draw of the capture model
    # on the renders' mean): above 1, the rendered route judges the renders, not the camera
    def feature_power(images):
        F = np.tensordot(M.T, np.stack(images), axes=1)
        return [float(np.mean(f[mask] ** 2)) for f in F]
    render_power = feature_power([od for _, od in half])
    capture_power = feature_power([cap(o, nm) - np.clip(o, 0.0, None)
                                   for (o, _), nm in zip(half, names)])
    rel = float(info.get("relative_error") or 0.0)  # what the design was made for beside it
    if rel:
        F2 = np.tensordot((M ** 2).T, np.stack([(rel * o) ** 2 for o, _ in half]), axes=1)
        capture_power = [c + float(np.mean(f[mask])) for c, f in zip(capture_power, F2)]
    render_ratio = [round(r / c, 4) if c > 0 else None
                    for r, c in zip(render_power, capture_power)]
    return {"captures": captures, "accuracy": accuracy, "recall_optical": optical["recall"],
            "pixels": n, "capture_model": used,
            "render_to_capture_noise": render_ratio,
            "render_noise_dominates": bool(any(r is not None and r > 1.0
                                               for r in render_ratio)),
            "passed": bool(all(c["passed"] for c in captures.values())
                           and accuracy["kmeans"]["matched"]["agree"]),
            "protocol": ("each capture rendered twice through the device (per pattern, the ± "
                         "patterns' samples), each render and each half of the series "
                         "captured with its own noise by the recorded capture model; "
                         "accuracy: the recorded classifiers (no refitting), optical against "
                         "digital at the same Monte Carlo noise on the same pixels ('matched': "
                         f"McNemar's exact test at {P_DESIGN:g}; k-means decides), and the "
                         "optical captures against the design's "
                         "cross-validated evaluation ('evaluation', ± its binomial SE); "
                         "'render_to_capture_noise': per feature, the variance of the "
                         "renders' own noise over that of the capture noise (with the "
                         "relative error the design was made for, if any; above 1 the "
                         "renders, not the camera, decide the optical route: more samples, "
                         "or a design for it, --relative-error)")}
