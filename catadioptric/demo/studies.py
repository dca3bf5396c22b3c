"""The paper's experiment in full (its section 4), as steps that compute and return results
(``catadioptric report`` composes them, :mod:`catadioptric.demo.report` writes the page):

- :func:`accuracy_curves` — accuracy against the number of captured images (a ± pair counts
  as two) for FDA (l = 1..c − 1), PCA (l = 1..``pca_max``), NMF (l = 1..``nmf_max``) and
  forward selection (l = 1..``fs_max``), plus uniform light and all basis images, by
  cross-validation with every pattern derived from the training folds only (FS re-runs its
  greedy search inside every training fold);
- :func:`second_object` — train on one object, inspect another of the same design (another
  board, or the same part with other within-class variation): patterns and k-means centres
  from all pixels of the first, the second captured optically under the FDA and PCA
  patterns;
- :func:`budget_study` — patterns designed for the camera and the number of captures
  (``catadioptric design``) against uniform light, FDA and the noise-aware FDA at equal
  captures and equal total exposure (:mod:`catadioptric.features.budget`);
- :func:`check_claims` — the paper's claims, each with standard errors.

Inside the folds and on the second object the scores of FS and the basis are image-space
(G·W), which stands in for optical captures where the demo's optical = image-space check
passed (stated in the report).
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from catadioptric.features import FDA, NMF, PCA
from catadioptric.features.evaluation import (KMeansClassifier, cross_validated_accuracy,
                                 cross_validated_curve)
from catadioptric.features.optical import optical_scores, pattern_pairs
from catadioptric.features.selection import ForwardSelection
from catadioptric.simulator.optics.patterns import uniform_pattern

from catadioptric.output.results import named_recall, se
from catadioptric.pipeline.renderers import Renderers
from catadioptric.pipeline.setup import build_setup
from catadioptric.pipeline.accuracy import fda_curve, identity_accuracy, image_counts, pca_curve


@dataclasses.dataclass(frozen=True)
class ReportConfig:
    pca_max: int = 25
    nmf_max: int = 10
    fs_max: int = 50
    second_spp: int = 256
    fs_pixels: int = 1000
    nmf_pixels: int = 1500
    # the budget study: one camera point (the README's table has three), stability's budget
    budget_captures: tuple = (2, 4)
    budget_full_well: float = 1e4  # [e⁻]
    budget_read_noise: float = 8.0  # [e⁻]
    budget_t_fw: float = 60.0  # total exposure [t_FW]
    budget_methods: tuple = ("uniform", "fda", "fda_noise", "design", "design_signed")


def budget_camera(cfg: ReportConfig):
    from catadioptric.simulator.capture.budget import Sensor
    return Sensor(full_well=cfg.budget_full_well, read_noise=cfg.budget_read_noise,
                  adc_bits=12)


def budget_study(X, y, uniform, settings, cfg: ReportConfig, classes=None) -> dict:
    """Every method of ``cfg.budget_methods`` at each number of captures, one camera point,
    by the paper's protocol with capture noise (:func:`catadioptric.features.budget.
    budget_accuracy`; R_ref the 99th percentile of the uniform image), the evaluations in
    parallel processes; and the designs fitted on all pixels (for the figures)."""
    from joblib import Parallel, delayed

    from catadioptric.features.budget import PROJECTOR, budget_accuracy
    sensor = budget_camera(cfg)
    r_ref = float(np.percentile(uniform, 99))
    tasks = [(k, m) for k in cfg.budget_captures for m in cfg.budget_methods]
    rows = Parallel(n_jobs=-1, backend="loky")(delayed(budget_accuracy)(
        X, y, uniform, m, captures=k, sensor=sensor, budget=cfg.budget_t_fw, r_ref=r_ref,
        projector=PROJECTOR, n_splits=settings.n_splits, seed=settings.seed)
        for k, m in tasks)
    out = {}
    for (k, m), r in zip(tasks, rows):
        # recall by class name, as every output keys it
        out.setdefault(str(k), {})[m] = {**r, "kmeans": round(r["kmeans"], 4),
                                         "linear": round(r["linear"], 4),
                                         "recall": named_recall(r["recall"], classes)}
    camera = {"full_well_e": sensor.full_well, "read_noise_e": sensor.read_noise,
              "adc_bits": sensor.adc_bits, "budget_t_fw": cfg.budget_t_fw, "r_ref": r_ref,
              "projector_bits": PROJECTOR.bits, "projector_gamma": PROJECTOR.gamma}
    designs = {str(k): budget_design(camera, k, seed=settings.seed).fit(X, y)
               for k in cfg.budget_captures}
    return {"accuracy": out, "camera": camera,
            "designs": {k: {"patterns": d.patterns_.T.tolist(),
                            "combination": d.combination_.tolist(),
                            "objective": d.objective_} for k, d in designs.items()},
            "protocol": (f"{settings.n_splits}-fold stratified CV; every method's patterns "
                         "fitted or designed on the training folds only; one noisy capture "
                         "of every pattern at an equal total exposure (shot and read noise, "
                         "frames, 12-bit ADC: the capture model of the stability maps; the "
                         f"patterns shown by a {PROJECTOR.bits}-bit projector linearised for "
                         f"γ {PROJECTOR.gamma:g}); "
                         "k-means, and a linear classifier beside it")}


def budget_design(camera: dict, captures: int, *, seed: int, **options):
    """The :class:`~catadioptric.features.design.PatternDesign` of ``captures`` captures at
    the budget study's ``camera`` (its record: full well, read noise, ADC bits, budget,
    R_ref) and projector; ``options``: the design's own (``instances``, …)."""
    from catadioptric.features.budget import PROJECTOR
    from catadioptric.features.design import PatternDesign
    return PatternDesign(captures=captures, full_well=camera["full_well_e"],
                         read_noise=camera["read_noise_e"], adc_bits=camera["adc_bits"],
                         budget=camera["budget_t_fw"], r_ref=camera["r_ref"],
                         projector=PROJECTOR, seed=seed, **options)


def levels(l_max):
    """Feature counts at which a curve is evaluated: every l up to 10, then every 5th."""
    return sorted(set(range(1, min(10, l_max) + 1)) | set(range(15, l_max + 1, 5)) | {l_max})


def nmf_levels(l_max):
    """NMF is refitted per level: 1, 2, 3, 4, then every 2nd component up to l_max."""
    return sorted(set(range(1, min(4, l_max) + 1)) | set(range(6, l_max + 1, 2)) | {l_max})


def subsample(A, b, n, seed):
    """A stratified subsample of at most n rows of A (labels b)."""
    if A.shape[0] <= n:
        return A
    rng = np.random.default_rng(seed)
    keep = np.concatenate([rng.choice(np.flatnonzero(b == c), max(1, int(n * np.mean(b == c))),
                                      replace=False) for c in np.unique(b)])
    return A[keep]


def accuracy_curves(X, y, uniform, basis, settings, cfg: ReportConfig, *,
                    log=lambda *a: None):
    """{method: {images captured: accuracy}} by cross-validation (module docstring);
    ``basis`` gives the ± splits their image counts."""
    s = settings
    m = X.shape[1]
    cv = dict(n_splits=s.n_splits, seed=s.seed)
    fda_pairs = pattern_pairs(FDA(shrinkage=s.fda_shrinkage).fit(X, y).loadings_, basis,
                              prefix="fda_")
    pca_max = min(cfg.pca_max, m)
    pca_pairs = pattern_pairs(PCA(n_components=pca_max).fit(X).loadings_, basis,
                              prefix="pca_")
    acc = {"uniform": {"1": identity_accuracy(uniform[:, None], y, cv=cv)},
           "fda": fda_curve(X, y, fda_pairs, shrinkage=s.fda_shrinkage, cv=cv)}
    log()
    acc["pca"] = pca_curve(X, y, pca_pairs, levels(pca_max), cv=cv)
    log()
    # NMF is not nested: one fit per level and fold, on a stratified subsample of the
    # training fold to bound the time; each component is one non-negative pattern
    acc["nmf"] = {str(l): cross_validated_accuracy(
        X, y, lambda A, b, l=l: NMF(n_components=l).fit(
            subsample(A, b, cfg.nmf_pixels, s.seed)).transform, **cv)
        for l in nmf_levels(min(cfg.nmf_max, m))}
    log()
    fs_max = min(cfg.fs_max, m)

    def fs_features(A, b):
        fs = ForwardSelection(n_features=fs_max, max_pixels=cfg.fs_pixels,
                              random_state=s.seed).fit(A, b)
        return lambda Z, l: Z[:, fs.selected_[:l]]
    curve = cross_validated_curve(X, y, fs_features, levels(fs_max), **cv)
    acc["fs"] = {str(l): float(a) for l, a in curve.items()}
    log()
    acc["basis_all"] = {str(m): identity_accuracy(X, y, cv=cv)}
    log()
    return {k: {i: round(a, 4) for i, a in v.items()} for k, v in acc.items()}


def second_object(setup, X, y, uniform1, settings, cfg: ReportConfig, *, design: dict,
                  camera: dict | None = None, log=lambda *a: None) -> dict:
    """Train on the first object, inspect a second of the same design (module docstring).
    ``design``: the budget study's 2-capture design of the first object
    (:func:`budget_study`'s ``designs["2"]``: ``patterns``, k × m, and ``combination``);
    ``camera`` (its ``camera``): also the 2-capture design made across instances — the
    first object and a third (``another(2)``), the between-instance scatter counted as
    noise (``instances = "nuisance"``) — inspecting the second the same way
    (``design_instances``)."""
    s = settings
    other = setup.obj.another(1)
    setup2 = build_setup(setup.cfg, rung=setup.rung, obj=other)
    rr2 = Renderers(setup2, s)
    log("  rendering the second object …")
    G2 = rr2.series(s.seed + 100, cfg.second_spp).render_basis()
    U2 = rr2.pattern(s.seed + 100, s.emitter_samples).render_one(uniform_pattern())
    m2 = setup2.mask
    X2, y2 = G2.reshape(G2.shape[0], -1).T[m2], setup2.y
    k = len(setup.classes)

    def inspect(train_scores, test_scores):
        clf = KMeansClassifier(k, seed=s.seed).fit(train_scores, y)
        return float(np.mean(clf.predict(test_scores) == y2))

    fda = FDA(shrinkage=s.fda_shrinkage).fit(X, y)
    # the PCA patterns the demo projects (pca_components): each ± part is one render per
    # pattern of the second object, the report's slowest step on the device rung
    pca = PCA(n_components=min(s.pca_components, X.shape[1])).fit(X)
    basis = setup.basis
    pairs_f = pattern_pairs(fda.loadings_, basis, prefix="f")
    pairs_p = pattern_pairs(pca.loadings_, basis, prefix="p")
    out = {"uniform": {"1": inspect(uniform1[:, None], U2.ravel()[m2][:, None])}}
    # the second object is inspected *optically*: the first one's patterns are projected
    rend2 = rr2.pattern(s.seed + 200, s.emitter_samples)
    log("  projecting the first object's FDA and PCA patterns onto the second …")
    opt_f = optical_scores(pairs_f, rend2).reshape(len(pairs_f), -1)[:, m2].T
    opt_p = optical_scores(pairs_p, rend2).reshape(len(pairs_p), -1)[:, m2].T
    lf, lp = range(1, len(pairs_f) + 1), range(1, len(pairs_p) + 1)
    out["fda"] = {str(n): inspect(X @ fda.loadings_[:, :l], opt_f[:, :l])
                  for l, n in zip(lf, image_counts(pairs_f))}
    out["pca"] = {str(n): inspect(X @ pca.loadings_[:, :l], opt_p[:, :l])
                  for l, n in zip(lp, image_counts(pairs_p))}
    image_space = {
        "fda": {str(n): inspect(X @ fda.loadings_[:, :l], X2 @ fda.loadings_[:, :l])
                for l, n in zip(lf, image_counts(pairs_f))},
        "pca": {str(n): inspect(X @ pca.loadings_[:, :l], X2 @ pca.loadings_[:, :l])
                for l, n in zip(lp, image_counts(pairs_p))}}
    # the design at 2 captures (the budget study's, of the first object): its two capture
    # patterns projected onto the second, the features combined from the captures
    from catadioptric.simulator.optics.patterns import Pattern
    P, comb = np.array(design["patterns"]).T, np.array(design["combination"])
    caps = [Pattern(f"design_{j + 1}", P[:, j]) for j in range(P.shape[1])]
    C2 = rend2.render(caps).reshape(len(caps), -1)[:, m2].T
    out["design"] = {"2": inspect(X @ P @ comb, C2 @ comb)}
    image_space["design"] = {"2": inspect(X @ P @ comb, X2 @ P @ comb)}
    if camera is not None:
        Pm, cm = _design_across(setup, X, y, s, cfg, camera, log)
        caps_m = [Pattern(f"design_instances_{j + 1}", Pm[:, j]) for j in range(Pm.shape[1])]
        C2m = rend2.render(caps_m).reshape(len(caps_m), -1)[:, m2].T
        out["design_instances"] = {"2": inspect(X @ Pm @ cm, C2m @ cm)}
        image_space["design_instances"] = {"2": inspect(X @ Pm @ cm, X2 @ Pm @ cm)}
    # forward selection picks basis patterns: their captures are the second object's
    # basis images
    n_fs = min(10, X.shape[1])
    fs = ForwardSelection(n_features=n_fs, max_pixels=cfg.fs_pixels, random_state=s.seed).fit(X, y)
    out["fs"] = {str(l): inspect(X[:, fs.selected_[:l]], X2[:, fs.selected_[:l]])
                 for l in range(1, n_fs + 1)}
    out["basis_all"] = {str(basis.m): inspect(X, X2)}
    out = {k_: {i: round(a, 4) for i, a in v.items()} for k_, v in out.items()}
    return {"accuracy": out,
            "image_space": {k_: {i: round(a, 4) for i, a in v.items()}
                            for k_, v in image_space.items()},
            "pixels": int(m2.sum()), "object": other.describe(),
            "protocol": ("patterns, k-means centres and cluster labels from all scored pixels "
                         "of the first object; the second captured optically under the FDA "
                         "and PCA patterns and the 2 designed capture patterns (designed "
                         "on the first object, and across it and a third: "
                         "design_instances) "
                         f"({s.emitter_samples} light samples, spp {s.spp}); "
                         "FS and the full basis use the second object's basis images; NMF is "
                         "not inspected across objects (its patterns are fitted per level); "
                         "'image_space' gives G₂·W for comparison")}


def _design_across(setup, X, y, s, cfg: ReportConfig, camera: dict, log):
    """(P, combination) of the 2-capture design across two instances: the first object
    (X, y) and a third one rendered here (``another(2)``, the second object's samples),
    ``instances = "nuisance"``, at the budget study's camera."""
    third = setup.obj.another(2)
    setup3 = build_setup(setup.cfg, rung=setup.rung, obj=third)
    log("  rendering a third object for the design across instances …")
    G3 = Renderers(setup3, s).series(s.seed + 300, cfg.second_spp).render_basis()
    X3, y3 = G3.reshape(G3.shape[0], -1).T[setup3.mask], setup3.y
    groups = np.concatenate([np.zeros(y.size, int), np.ones(y3.size, int)])
    d = budget_design(camera, 2, seed=s.seed, instances="nuisance").fit(
        np.vstack([X, X3]), np.concatenate([y, y3]), groups)
    return d.patterns_, d.combination_


def check_claims(acc: dict, n: int, optical_vs_digital: dict,
                 optical_design: dict | None = None) -> list[dict]:
    """The paper's three claims, each with standard errors and whether it holds; the third
    (optical = image-space) covers the designed captures where ``optical_design``
    (:func:`catadioptric.pipeline.optical_check.compare_design`) is given."""
    def best(method, max_images=None):
        items = [(int(k), v) for k, v in acc[method].items()
                 if max_images is None or int(k) <= max_images]
        return max(items, key=lambda t: t[1]) if items else (None, -1.0)

    fda_n, fda_best = best("fda")
    fda4 = acc["fda"].get("4")
    others = {m: best(m) for m in acc if m != "fda"}
    top_m, (top_n, top_a) = max(others.items(), key=lambda t: t[1][1])
    # the paper's 3 classes give FDA 2 discriminants = 4 images; with c classes FDA has
    # c − 1 discriminants (2(c − 1) images), and the claim is checked at that count
    fda_k, fda_a = ("4", fda4) if fda4 is not None else (str(fda_n), fda_best)
    c1 = {"claim": "FDA patterns with 4 images give the best accuracy",
          "paper": "FDA, 4 images: the best of all methods (paper Fig. 4b)",
          "fda_4": fda4, "fda": {"images": int(fda_k), "accuracy": fda_a},
          "best_other": {"method": top_m, "images": top_n, "accuracy": top_a}}
    if fda4 is None:
        c1["note"] = (f"checked at {fda_k} images: FDA has c − 1 = {len(acc['fda'])} "
                      f"discriminant(s) here, the paper's 3 classes gave it 2 (4 images)")
    two_se = 2 * math.sqrt(se(fda_a, n) ** 2 + se(top_a, n) ** 2)
    c1.update(margin=round(fda_a - top_a, 4), two_se=round(two_se, 4),
              holds=bool(fda_a > top_a), significant=bool(fda_a - top_a > two_se))
    le2 = {m: best(m, 2) for m in acc}
    le2 = {m: v for m, v in le2.items() if v[0] is not None}
    top2 = max(le2.items(), key=lambda t: t[1][1])
    c2 = {"claim": "with at most 2 images PCA is best",
          "paper": "PCA best at ≤ 2 images (paper Fig. 4b)",
          "at_most_2_images": {m: {"images": v[0], "accuracy": v[1]} for m, v in le2.items()},
          "winner": top2[0], "holds": bool(top2[0] == "pca")}
    if "pca" in le2:
        c2["pca_within_two_se_of_winner"] = bool(
            top2[1][1] - le2["pca"][1] <= 2 * se(top2[1][1], n))
    c3 = {"claim": "optical and image-space scores agree",
          "paper": "optical = image-space by linearity (eqs. 11–16)",
          "optical_vs_digital": optical_vs_digital,
          "holds": bool(optical_vs_digital) and all(v["passed"]
                                                    for v in optical_vs_digital.values())}
    for c in (c1, c2):
        # a claim that fails by less than the noise is not refuted: its two sides are
        # within 2 SE (c1's margin against its two_se; c2: PCA within 2 SE of the winner)
        noise = (c.get("pca_within_two_se_of_winner", False) if c is c2
                 else abs(c["margin"]) <= c["two_se"])
        c["verdict"] = ("holds" if c["holds"] else "within noise" if noise
                        else "does NOT hold")
    if optical_design is not None:
        c3["designed_captures"] = {k: v["passed"] for k, v in optical_design["captures"].items()}
        c3["design_accuracy_within_1_se"] = optical_design["accuracy"]["kmeans"]["within_1_se"]
        c3["holds"] = c3["holds"] and bool(optical_design["passed"])
    c3["verdict"] = "holds" if c3["holds"] else "does NOT hold"
    return [c1, c2, c3]
