"""Patterns designed for the part, the camera and the number of captures, at a photon budget.

FDA (eq. 17) is the best linear projection for classes of equal covariance seen without
capture noise. What a capture adds is noise that depends on the pattern: a pattern p over
the m basis caps (weights in [0, 1], what the projector can show) captured for an
exposure t gives the image c = G·p (eq. 9, the pixels' radiances under p, [W/(sr·m²)]) plus
shot noise ∝ c/t and read noise ∝ 1/t² — the capture model of
:mod:`catadioptric.simulator.capture.budget` (the one ``stability`` uses), with the budget
B [t_FW] split equally over the k captures (t = B/k). A dim pattern is cheap in shot noise
and drowned by read noise; a pattern that lights everything carries the shot noise of all
of it. The criterion here sees both.

**Criterion** (noise-aware Fisher). Captures C = G·P (P: m × k, the k patterns), features
F = C·M (M: k × l; the identity for non-negative patterns, or ±1 pairs: a ± pattern is two
captures, F = c⁺ − c⁻). With the within- and between-class scatter S_W, S_B of the basis
images (per pixel: covariances, class-size weighted as in eq. 17, or every class weighing
the same, ``class_weight="balanced"``) and the captures' noise — independent per capture,
with the mean variance over the pixels D_jj = a·ḡᵀp_j + n_j·b (ḡ: the mean basis image
over the pixels, weighted as S_W; a = R_ref/(FW·t), b = (σ_r² + Δ²/12)·a² per frame; n_j the
frames that capture j needs, set by its own brightest pixel, max_x (G·p_j)(x), as the
capture model splits it: :class:`CaptureNoise`)::

    J(P) = tr( A⁻¹ B ),   A = Mᵀ(PᵀS_W P + D(P))M,   B = MᵀPᵀS_B P M.

J is the sum of the generalised eigenvalues: Fisher's criterion of the noisy features. Its
gradient is analytic (:func:`objective`): with Q = PM and K = A⁻¹BA⁻¹,
∂J/∂P = 2(S_B Q A⁻¹ − S_W Q K)Mᵀ − a·ḡ·diag(MKMᵀ)ᵀ − b·(∂n_j/∂p_j)·(MKMᵀ)_jj, the last
term with n_j relaxed to max(1, peak_j·t/(0.95·R_ref)) (the ceiling's steps have no
gradient; J is reported with them). It is maximised over the box
[0, 1]^{m×k} with SciPy's L-BFGS-B from several starts (uniform light, the FDA and PCA
directions split into their ± parts, random patterns from ``seed``): deterministic for a
seed, on one BLAS thread whatever the machine's count. Without noise (a = b = 0) and with ± pairs, J's maximum is FDA's: the direction
S_W⁻¹(μ₁ − μ₀) for two classes (the Bayes-optimal projection for two Gaussian classes of
equal covariance), which the tests check.

**Noise-aware FDA** (:class:`NoiseAwareFDA`, the closed-form baseline): FDA's eigenproblem
with S_W + N instead of a fixed shrinkage γ, N the capture noise of a score at the budget.
A loading w projected as a ± pair (scales s± = max w±) has the noise
a·(s⁺ḡᵀw⁺ + s⁻ḡᵀw⁻) + b·(s⁺² + s⁻²); for a pattern spread over the caps (|w_j| ≈ s) that is
(a·Σ_j ḡ_j + 2n̄b)/m · ‖w‖², so N = ((a·Σ_j ḡ_j + 2n̄b)/m)·I: a ridge set by the camera and
the budget, exact for patterns of even magnitude and an approximation for the others (n̄:
the parts' mean frames, a fixed point of the solve).

**Projector**: what the projector shows of a weight is its level (``bits``, linearised for
an assumed γ: :class:`~catadioptric.simulator.capture.camera.ProjectorModel`, cap-level as
in stability's map (b)); the design's optimum is snapped to those levels and its
combination fitted to what is shown.

Units: G in radiance [W/(sr·m²)] (relative: calibrated unit radiance at F = 1); R_ref, the
radiance that fills the full well in t_FW, is the 99th percentile over the pixels of the
brightest pattern the basis can make (every cap at full output, G·1) unless given.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import scipy.linalg
import scipy.optimize
from sklearn.utils.validation import check_X_y

from catadioptric.simulator.capture.budget import Sensor, frames_needed
from catadioptric.simulator.errors import InputError

from .linear import FDA, PCA, _fix_signs, _Linear, check_classes_of

CLASS_WEIGHTS = ("size", "balanced")
#: How a design sees several instances of the part (:func:`criterion_terms`): their pixels
#: pooled; pooled with the between-instance scatter of the class means weighted up
#: (``nuisance``); the mean of the per-instance criteria; their worst case.
INSTANCE_CRITERIA = ("pooled", "nuisance", "mean", "worst")
#: What a design maximises per instance: Fisher's criterion (the classes' scatter, weighted
#: by ``class_weight``), or its worst class pair (every pair's two-class Fisher ratio, the
#: smallest: no pair of classes, a rare defect against the good part included, is given up
#: for the others), or ``balanced_logistic``: not a Fisher ratio but the deployed
#: classifier's own directions — a multinomial logistic regression on the basis images with
#: every class weighing the same, its logit differences projected as ± pairs
#: (:func:`logistic_loadings`).
OBJECTIVES = ("fisher", "worst_pair", "balanced_logistic")
#: ``nuisance``'s default weight λ of the between-instance scatter (S_W,inst + λ·S_I; λ = 1
#: is the pooled scatter).
INSTANCE_WEIGHT = 10.0
#: The power of the generalised mean that stands for a minimum while optimising
#: (M_p = (mean J_t^p)^(1/p), p < 0: smooth and scale-free, → min J_t as p → −∞); the
#: result is judged by the exact minimum.
SOFT_MIN_POWER = -12.0
#: The most frames one capture may be split into (a budget that fills the well more often
#: is refused: every frame is a camera read, and simulating them takes their time).
MAX_FRAMES = 10_000
#: The most solves of :class:`NoiseAwareFDA`'s fixed point over its parts' frames.
FRAME_ITERATIONS = 5


@dataclasses.dataclass(frozen=True)
class CaptureNoise:
    """The capture noise of one capture at exposure t, per pixel of radiance c in a capture
    whose brightest pixel is ``peak``: Var = shot·c + n(peak)·read
    (:func:`catadioptric.simulator.capture.budget.predicted_variance`), n(peak) the frames
    that keep that pixel below the full well (:func:`~catadioptric.simulator.capture.budget.
    frames_needed`): a dim pattern needs fewer frames, hence less read noise, than R_ref's.

    ``shot`` [W/(sr·m²)]: R_ref/(FW·t); ``read`` [(W/(sr·m²))²]: per frame,
    (σ_r² + Δ²/12)·shot² (Δ the ADC step in e⁻); ``frames_per_radiance``
    [1/(W/(sr·m²))]: t/(0.95·R_ref), so that n(peak) = max(1, ⌈peak·frames_per_radiance⌉)
    (0: one frame whatever the peak); ``relative`` [1]: the error not the camera's (its
    field). All 0: no noise."""

    shot: float = 0.0
    read: float = 0.0
    frames_per_radiance: float = 0.0
    #: the relative error of a capture's radiance that is not the camera's [1]: independent
    #: from capture to capture and pixel to pixel, Var = (relative·c)² — what the
    #: projector's drift and flicker and a model's error (the simulator's own Monte Carlo
    #: noise) add; a feature that is the small difference of two large captures amplifies
    #: it, which the camera's noise alone does not show (:func:`capture_variance`)
    relative: float = 0.0

    @classmethod
    def at_budget(cls, sensor: Sensor, *, budget: float, captures: int, r_ref: float
                  ) -> "CaptureNoise":
        """The noise of each of ``captures`` equal captures within ``budget`` [t_FW], R_ref
        the radiance that fills the well in t_FW (budget.py). Refused: a budget at which a
        capture whose brightest pixel is R_ref needs more than :data:`MAX_FRAMES` frames."""
        if not (isinstance(captures, (int, np.integer)) and captures >= 1):
            raise InputError(f"captures must be an integer >= 1, got {captures!r}")
        if not (isinstance(budget, (int, float)) and math.isfinite(budget) and budget > 0):
            raise InputError(f"budget must be a finite number > 0 [t_FW], got {budget!r}")
        if not (math.isfinite(r_ref) and r_ref > 0):
            raise InputError(f"the reference radiance must be > 0, got {r_ref!r} (a series "
                             "without light?)")
        t = budget / captures
        n = frames_needed(r_ref, t, sensor, r_ref)
        if n > MAX_FRAMES:
            raise InputError(f"budget {budget:g} t_FW over {captures} capture(s) fills the "
                             f"well {n} times per capture (each filling one frame of its "
                             f"own): at most {MAX_FRAMES}; lower the budget")
        shot = r_ref / (sensor.full_well * t)
        var_e = sensor.read_noise ** 2
        if sensor.adc_bits:
            var_e += (sensor.full_well / (2 ** sensor.adc_bits - 1)) ** 2 / 12
        return cls(shot=float(shot), read=float(var_e * shot ** 2),
                   frames_per_radiance=float(t / (0.95 * r_ref)))

    def frames(self, peak, *, relaxed: bool = False):
        """n(peak): the frames of a capture whose brightest pixel is ``peak``; ``relaxed``:
        without the ceiling (max(1, peak·frames_per_radiance), continuous in the pattern:
        what the optimiser sees)."""
        x = np.maximum(np.asarray(peak, dtype=np.float64), 0.0) * self.frames_per_radiance
        return np.maximum(1.0, x if relaxed else np.ceil(x))


def shown(P, projector=None) -> np.ndarray:
    """What the projector shows of patterns P (m × k, weights in [0, 1]): every weight
    through the :class:`~catadioptric.simulator.capture.camera.ProjectorModel` (its levels,
    cap-level as stability's map (b)); None or an ideal projector: P itself."""
    if projector is None or projector.is_ideal:
        return P
    return np.asarray(projector.emitted(P), dtype=np.float64)


def pm_plan(W: np.ndarray):
    """The ± plan of loadings W (m × l): P holds each loading's positive and negative parts
    scaled to a maximum of 1 (a part that is zero everywhere: a dark capture), M the scales
    (+s⁺, −s⁻), so that C·M = X·W."""
    m, l = W.shape
    P = np.zeros((m, 2 * l))
    M = np.zeros((2 * l, l))
    for i in range(l):
        for j, part in enumerate((np.maximum(W[:, i], 0), np.maximum(-W[:, i], 0))):
            s = part.max()
            if s > 0:
                P[:, 2 * i + j] = part / s
                M[2 * i + j, i] = s if j == 0 else -s
    return P, M


def reference_radiance(X) -> float:
    """R_ref: the 99th percentile of the pixels under every cap at full output (G·1)."""
    return float(np.percentile(np.asarray(X, float).sum(axis=1), 99))


def scatter(X, y, class_weight: str = "size"):
    """(S_W, S_B, ḡ): per-pixel within- and between-class scatter of the rows of X and the
    mean row, weighted by class size (eq. 17 over n) or every class the same."""
    if class_weight not in CLASS_WEIGHTS:
        raise InputError(f"class_weight must be one of {CLASS_WEIGHTS}, got {class_weight!r}")
    classes, yi = check_classes_of(y, "a design")
    c = classes.size
    means = np.stack([X[yi == k].mean(axis=0) for k in range(c)])
    counts = np.bincount(yi).astype(float)
    w = counts / counts.sum() if class_weight == "size" else np.full(c, 1.0 / c)
    centred = X - means[yi]
    sw = sum(w[k] * centred[yi == k].T @ centred[yi == k] / counts[k] for k in range(c))
    g = w @ means
    d = means - g
    sb = (d * w[:, None]).T @ d
    return sw, sb, g


def instance_scatter(X, y, groups, class_weight: str = "size"):
    """(S_W,inst, S_I): the within-class scatter within each instance (averaged over the
    instances by their pixels of each class) and the between-instance scatter of each
    class's mean, both weighted over the classes as :func:`scatter`; their sum is the
    pooled S_W (the law of total covariance), which the tests check."""
    classes, yi = check_classes_of(y, "a design")
    groups = np.asarray(groups)
    c = classes.size
    counts = np.bincount(yi, minlength=c).astype(float)
    w = counts / counts.sum() if class_weight == "size" else np.full(c, 1.0 / c)
    m = X.shape[1]
    sw, si = np.zeros((m, m)), np.zeros((m, m))
    for k in range(c):
        rows = yi == k
        mu = X[rows].mean(axis=0)
        for gname in np.unique(groups[rows]):
            sel = rows & (groups == gname)
            mu_g = X[sel].mean(axis=0)
            d = X[sel] - mu_g
            share = sel.sum() / counts[k]
            sw += w[k] * d.T @ d / counts[k]
            si += w[k] * share * np.outer(mu_g - mu, mu_g - mu)
    return sw, si


def _pair_scatters(X, y):
    """(μ_a − μ_b)(μ_a − μ_b)ᵀ for every pair of classes a < b: each pair's between-class
    scatter of a two-class Fisher ratio."""
    classes, yi = check_classes_of(y, "a design")
    means = [X[yi == k].mean(axis=0) for k in range(classes.size)]
    return [np.outer(means[a] - means[b], means[a] - means[b])
            for a in range(classes.size) for b in range(a + 1, classes.size)]


def check_instances(y, groups) -> np.ndarray:
    """The instance of every row, checked: one per row, at least two instances, every class
    in every instance (a per-instance criterion needs each class's mean there)."""
    groups = np.asarray(groups)
    if groups.shape != (len(y),):
        raise InputError(f"groups must give one instance per row ({len(y)}), got shape "
                         f"{groups.shape}")
    names = np.unique(groups)
    if names.size < 2:
        raise InputError("a design across instances needs at least two instances")
    classes = np.unique(y)
    for gname in names:
        missing = np.setdiff1d(classes, np.unique(np.asarray(y)[groups == gname]))
        if missing.size:
            raise InputError(f"instance {gname!r} has no pixels of class(es) "
                             f"{missing.tolist()}: every class must be in every instance")
    return groups


def criterion_terms(X, y, groups=None, *, class_weight: str = "size",
                    instances: str = "pooled", objective: str = "fisher",
                    instance_weight: float = INSTANCE_WEIGHT):
    """The Fisher ratios a design aggregates: a list over instances of lists of (S_W, S_B,
    ḡ, R) (R: the rows' second moment, :func:`second_moment`), and how each level is
    aggregated (``"sum"``, ``"mean"`` or ``"min"``).

    - one instance, or ``pooled``: the scatter of all rows (the current design);
      ``nuisance``: S_W,inst + λ·S_I (:func:`instance_scatter`; λ = ``instance_weight``),
      the direction in which the class means move from instance to instance counted as
      λ times noise (nuisance-attribute projection as λ → ∞);
    - ``mean`` and ``worst``: each instance's own scatter, the criteria averaged or their
      minimum taken (a robust Fisher criterion over the instances given);
    - ``objective = worst_pair``: within an instance (or the pooled rows), every class
      pair's own ratio, their minimum; ``fisher``: S_B, one ratio.
    """
    if instances not in INSTANCE_CRITERIA:
        raise InputError(f"instances must be one of {INSTANCE_CRITERIA}, got {instances!r}")
    if objective not in OBJECTIVES[:2]:
        raise InputError(f"objective must be one of {OBJECTIVES[:2]} (a Fisher criterion), "
                         f"got {objective!r}")
    if not (math.isfinite(instance_weight) and instance_weight >= 0):
        raise InputError(f"instance_weight must be a finite number >= 0, got "
                         f"{instance_weight!r}")
    if groups is not None:
        groups = check_instances(y, groups)

    def ratios(Xs, ys, sw=None):
        sw0, sb, g = scatter(Xs, ys, class_weight)
        r = second_moment(sw0, sb, g)
        sw = sw0 if sw is None else sw
        if objective == "fisher":
            return [(sw, sb, g, r)]
        return [(sw, b, g, r) for b in _pair_scatters(Xs, ys)]
    inner = "sum" if objective == "fisher" else "min"
    if groups is None or instances == "pooled":
        return [ratios(X, y)], ("sum", inner)
    if instances == "nuisance":
        sw_inst, s_i = instance_scatter(X, y, groups, class_weight)
        return [ratios(X, y, sw_inst + instance_weight * s_i)], ("sum", inner)
    terms = [ratios(X[groups == gname], np.asarray(y)[groups == gname])
             for gname in np.unique(groups)]
    return terms, ("mean" if instances == "mean" else "min", inner)


def _aggregate(values, how: str, soft: bool):
    """(the aggregate of ``values``, its derivative with respect to each): their sum, mean,
    or minimum (``soft``: :data:`SOFT_MIN_POWER`'s generalised mean, differentiable)."""
    v = np.asarray(values, dtype=np.float64)
    if how == "sum" or v.size == 1:
        return float(v.sum()), np.ones_like(v)
    if how == "mean":
        return float(v.mean()), np.full_like(v, 1.0 / v.size)
    if not soft:
        i = int(np.argmin(v))
        return float(v[i]), np.eye(v.size)[i]
    if np.any(v <= 0):
        i = int(np.argmin(v))
        return float(v[i]), np.eye(v.size)[i]
    p = SOFT_MIN_POWER
    base = v.min()
    r = (v / base) ** p
    mean = r.mean()
    agg = base * mean ** (1.0 / p)
    return float(agg), (agg / v) * r / (v.size * mean)


def aggregate_objective(P, terms, how, M, noise: "CaptureNoise", X=None, *,
                        relaxed: bool = True, soft: bool = True):
    """(J, ∂J/∂P) of a design's terms (:func:`criterion_terms`): each ratio's
    :func:`objective`, aggregated over pairs, then over instances (``how``); ``soft``:
    minima as :data:`SOFT_MIN_POWER`'s generalised mean (the optimiser's), else exact."""
    outer, inner = how
    per, grads = [], []
    for group in terms:
        vals = [objective(P, sw, sb, g, M, noise, X, relaxed=relaxed, moment=r)
                for sw, sb, g, r in group]
        j, dj = _aggregate([v[0] for v in vals], inner, soft)
        per.append(j)
        grads.append(sum(d * v[1] for d, v in zip(dj, vals)))
    J, dJ = _aggregate(per, outer, soft)
    return J, sum(d * g for d, g in zip(dJ, grads))


def per_instance(P, terms, how, M, noise: "CaptureNoise", X=None) -> list[float]:
    """Each instance's criterion (exact: frames with their ceiling, exact minima) of
    patterns P: the terms' inner aggregate per instance."""
    return [_aggregate([objective(P, sw, sb, g, M, noise, X, relaxed=False, moment=r)[0]
                        for sw, sb, g, r in group], how[1], False)[0] for group in terms]


def combination(captures: int, signed: bool) -> np.ndarray:
    """M (k × l): features from captures — the identity, or ± pairs (c₁ − c₂, c₃ − c₄, …)."""
    if not signed:
        return np.eye(captures)
    if captures % 2:
        raise InputError(f"signed patterns are ± pairs, two captures each: captures must be "
                         f"even, got {captures}")
    M = np.zeros((captures, captures // 2))
    for i in range(captures // 2):
        M[2 * i, i], M[2 * i + 1, i] = 1.0, -1.0
    return M


def capture_variance(P, g, noise: CaptureNoise, X=None, *, relaxed: bool = False,
                     moment=None):
    """(D, peak, active): the mean noise variance over the pixels of each capture of P
    (m × k), D_j = shot·ḡᵀp_j + n_j·read, n_j the frames of its brightest pixel among the
    rows of X (n × m; None: one frame each), and what the gradient needs: the index of that
    pixel per capture and whether its frames grow with it (relaxed n_j > 1). With
    ``noise.relative`` also relative²·p_jᵀRp_j, R = ``moment`` the pixels' second moment
    E[x xᵀ] (weighted as ḡ; :func:`second_moment`): the mean of (relative·c)²."""
    k = P.shape[1]
    n, idx, active = np.ones(k), None, np.zeros(k, bool)
    if X is not None and noise.frames_per_radiance > 0:
        C = X @ P
        idx = np.argmax(C, axis=0)
        peak = C[idx, np.arange(k)]
        n = noise.frames(peak, relaxed=relaxed)
        active = peak * noise.frames_per_radiance > 1.0
    d = noise.shot * (g @ P) + noise.read * n
    if noise.relative:
        if moment is None:
            raise InputError("a relative capture error needs the pixels' second moment")
        d = d + noise.relative ** 2 * np.einsum("ij,ik,kj->j", P, moment, P)
    return d, idx, active


def second_moment(sw, sb, g):
    """E[x xᵀ] of the rows, weighted as :func:`scatter` weighs them: S_W + S_B + ḡḡᵀ."""
    return sw + sb + np.outer(g, g)


def objective(P, sw, sb, g, M, noise: CaptureNoise, X=None, *, relaxed: bool = True,
              ridge: float = 1e-12, moment=None):
    """(J, ∂J/∂P): the noise-aware Fisher criterion of patterns P (m × k) and its gradient
    (module docstring). X (n × m, or None): the pixels whose brightest one sets each
    capture's frames; ``relaxed``: their count without the ceiling (continuous in P, what
    the optimiser maximises; the ceiling's steps have no gradient). ``ridge`` (relative to
    tr A) keeps A invertible when the noise is off and a feature vanishes. ``moment``: the
    pixels' second moment, for ``noise.relative`` (:func:`capture_variance`)."""
    Q = P @ M
    d, idx, active = capture_variance(P, g, noise, X, relaxed=relaxed, moment=moment)
    A = Q.T @ sw @ Q + M.T @ np.diag(d) @ M
    A = A + ridge * max(np.trace(A), 1e-300) * np.eye(A.shape[0])
    B = Q.T @ sb @ Q
    Ai = np.linalg.inv(A)
    J = float(np.trace(Ai @ B))
    K = Ai @ B @ Ai
    dD = np.diag(M @ K @ M.T)  # −∂J/∂D_jj
    grad = 2.0 * (sb @ Q @ Ai - sw @ Q @ K) @ M.T
    grad -= noise.shot * np.outer(g, dD)
    if noise.relative:
        grad -= 2.0 * noise.relative ** 2 * (moment @ P) * dD
    if relaxed:
        for j in np.flatnonzero(active):  # n_j = peak_j·rate: ∂n_j/∂p_j = rate·x_peak
            grad[:, j] -= noise.read * dD[j] * noise.frames_per_radiance * X[idx[j]]
    return J, grad


def _starts(X, y, captures, signed, rng, restarts):
    """Starting patterns (m × k): uniform light, FDA's and PCA's directions split into ±
    parts, and ``restarts`` random ones."""
    m = X.shape[1]
    c = np.unique(y).size
    dirs = [FDA(shrinkage=0.3).fit(X, y).loadings_[:, i] for i in range(c - 1)]
    dirs += [PCA(n_components=min(m, captures)).fit(X).loadings_[:, i]
             for i in range(min(m, captures))]
    starts = []
    for offset in range(2):
        cols = []
        for i in range(captures):
            if signed:
                w = dirs[(i // 2 + offset) % len(dirs)]
                part = np.maximum(w if i % 2 == 0 else -w, 0)
            else:
                w = dirs[(i + offset) % len(dirs)]
                part = np.maximum(w, 0) if i % 2 == 0 else np.maximum(-w, 0)
            cols.append(part / part.max() if part.max() > 0 else np.full(m, 0.5))
        starts.append(np.stack(cols, 1))
    starts.append(np.clip(np.full((m, captures), 0.5) + 0.05 * rng.standard_normal(
        (m, captures)), 0, 1))
    starts += [rng.random((m, captures)) for _ in range(restarts)]
    return starts


def design(X, y, *, captures: int, noise: CaptureNoise, signed: bool = False,
           class_weight: str = "size", projector=None, seed: int = 0, restarts: int = 4,
           maxiter: int = 500, groups=None, instances: str = "pooled",
           objective: str = "fisher", instance_weight: float = INSTANCE_WEIGHT) -> dict:
    """Maximise J over P ∈ [0, 1]^{m×k} (module docstring), each capture's frames from its
    brightest pixel among the rows of X (relaxed, without the ceiling, while optimising).
    ``projector`` (a :class:`~catadioptric.simulator.capture.camera.ProjectorModel`, None:
    ideal): the optimum is shown through it (cap-level, as stability's map (b): every
    projector pixel of a cap shows the cap's weight through the model), and the
    combination and J are those of what it shows. Returns ``patterns`` (m × k: what the
    projector shows, each weight one of its levels), ``combination`` (k × l': M times
    :func:`discriminants`, the captures' features), ``objective`` J (exact frames) and
    ``starts``: J (relaxed) from every start.

    ``groups`` (the instance of every row), ``instances``, ``objective``,
    ``instance_weight``: what the criterion sees (:func:`criterion_terms`); a minimum (the
    worst instance, the worst pair) is optimised as :data:`SOFT_MIN_POWER`'s generalised
    mean from the starts and from the optimum of the mean (of the instances' criteria,
    of the pairs' ratios), and judged by the exact minimum, so that it is never below what
    the mean's optimum gives its worst term. Also returned: ``per_instance``, each
    instance's criterion at the patterns shown (None for one instance)."""
    if not np.all(np.isfinite(np.asarray(X, dtype=np.float64))):
        raise InputError("the series holds non-finite values")
    X, y = check_X_y(X, y, dtype=np.float64)
    terms, how = criterion_terms(X, y, groups, class_weight=class_weight,
                                 instances=instances, objective=objective,
                                 instance_weight=instance_weight)
    sw, sb, g, moment = _effective_scatter(X, y, groups, class_weight, instances,
                                           objective, instance_weight)
    M = combination(captures, signed)
    if captures > X.shape[1] and not signed:
        raise InputError(f"captures ({captures}) must be at most the m = {X.shape[1]} basis "
                         f"images (X has n_features = {X.shape[1]})")
    m, k = X.shape[1], captures
    rng = np.random.default_rng(seed)

    # the brightest pixel of a capture is among a few rows: those brightest under some cap
    # or under all of them; the optimiser sees these, and each run ends with the check over
    # every row, adding the brightest where it is not among them and going on from there,
    # so that the optimum's frames are those of all the pixels
    rows = [_peak_candidates(X)]
    cand = [X[rows[0]]]  # their values, gathered when rows change, not at every evaluation

    def f(v, aim):
        J, G = aggregate_objective(v.reshape(m, k), terms, aim, M, noise, cand[0])
        return -J, -G.ravel()

    def run(P0, aim=how):
        """L-BFGS-B from P0 over the candidate rows, then (the frames depending on the
        brightest pixel) the check over every row: a capture whose brightest pixel lies
        outside the candidates and needs more than one frame adds it, and the run goes on
        from there. Returns the optimum and its relaxed J over every row."""
        for _ in range(PEAK_ROUNDS):
            r = scipy.optimize.minimize(f, P0, args=(aim,), jac=True, method="L-BFGS-B",
                                        bounds=[(0.0, 1.0)] * (m * k),
                                        options={"maxiter": maxiter})
            if noise.frames_per_radiance == 0:
                break
            C = X @ r.x.reshape(m, k)
            peak = C.max(axis=0)
            missed = ((peak > (cand[0] @ r.x.reshape(m, k)).max(axis=0))
                      & (peak * noise.frames_per_radiance > 1.0))
            if not missed.any():
                break
            rows[0] = np.union1d(rows[0], np.argmax(C[:, missed], axis=0))
            cand[0] = X[rows[0]]
            P0 = r.x
        return r.x, aggregate_objective(r.x.reshape(m, k), terms, how, M, noise, X,
                                        soft=False)[0]
    starts = [P0.ravel() for P0 in _starts(X, y, captures, signed, rng, restarts)]
    mean_how = tuple("mean" if h == "min" else h for h in how)
    if mean_how != how:  # a minimum: also from the optimum of the mean
        starts.append(max((run(P0, mean_how) for P0 in starts), key=lambda t: (
            np.isfinite(t[1]), aggregate_objective(t[0].reshape(m, k), terms, mean_how, M,
                                                   noise, X, soft=False)[0]))[0])
    best, best_J, results = None, -np.inf, []
    for P0 in starts:
        candidates = [run(P0)]
        if mean_how != how and P0 is starts[-1]:  # the mean's optimum itself
            candidates.append((P0, aggregate_objective(P0.reshape(m, k), terms, how, M,
                                                       noise, X, soft=False)[0]))
        for x, J in candidates:
            results.append(float(J))
            if np.isfinite(J) and (best is None or J > best_J):
                best, best_J = x, J
    if best is None:
        raise InputError("the design's criterion is not finite from any start (no light, "
                         "or no noise and no within-class variance)")
    P = shown(best.reshape(m, k), projector)
    J = aggregate_objective(P, terms, how, M, noise, X, relaxed=False, soft=False)[0]
    return {"patterns": P, "combination": M @ discriminants(
                P, sw, sb, g, M, noise, np.unique(y).size, X, moment=moment),
            "objective": J, "starts": results,
            "per_instance": (per_instance(P, terms, how, M, noise, X) if len(terms) > 1
                             else None)}


def logistic_loadings(X, y, l: int, *, seed: int = 0) -> np.ndarray:
    """W (m × l): the logit differences of a multinomial logistic regression fitted on the
    rows X (standardised, every class weighing the same: ``class_weight="balanced"``),
    w_c − w_ref for the classes c other than the largest (ref, the good part), the rarest
    first, in the rows' own units: the directions in which the balanced linear classifier
    of all m basis images decides, which l = c − 1 ± pairs reproduce exactly (without
    noise)."""
    from sklearn.linear_model import LogisticRegression
    classes, yi = check_classes_of(y, "a design")
    c = classes.size
    if not 1 <= l <= c - 1:
        raise InputError(f"balanced_logistic: {l} ± pair(s) for {c} classes; at most c − 1 "
                         f"= {c - 1}")
    mu, sd = X.mean(axis=0), X.std(axis=0)
    sd = np.where(sd > 0, sd, 1.0)
    lr = LogisticRegression(max_iter=5000, class_weight="balanced", random_state=seed)
    lr.fit((X - mu) / sd, yi)
    coef = lr.coef_ / sd if c > 2 else np.vstack([np.zeros(X.shape[1]), lr.coef_[0] / sd])
    counts = np.bincount(yi, minlength=c)
    ref = int(np.argmax(counts))
    others = sorted((k for k in range(c) if k != ref), key=lambda k: counts[k])
    return _fix_signs(np.stack([coef[k] - coef[ref] for k in others[:l]], 1))


def _effective_scatter(X, y, groups, class_weight, instances, objective, instance_weight):
    """(S_W, S_B, ḡ, R) whose discriminants combine a design's captures into features
    (:func:`discriminants`): the pooled rows' (``nuisance``: S_W,inst + λ·S_I), S_B with
    every class the same for ``worst_pair`` (no pair weighed by its classes' sizes), and
    the pooled rows' second moment R (:func:`second_moment`). ``groups`` as
    :func:`criterion_terms` checked them."""
    sw, sb, g = scatter(X, y, class_weight)
    moment = second_moment(sw, sb, g)
    if objective == "worst_pair":
        sb = scatter(X, y, "balanced")[1]
    if groups is not None and instances == "nuisance":
        sw_inst, s_i = instance_scatter(X, y, groups, class_weight)
        sw = sw_inst + instance_weight * s_i
    return sw, sb, g, moment


#: Rows under each cap, and under all of them, among which the optimiser looks for each
#: capture's brightest pixel (:func:`_peak_candidates`), and the most rounds of adding the
#: brightest of all the rows where it was not among them.
PEAK_CANDIDATES = 16
PEAK_ROUNDS = 4


def _peak_candidates(X) -> np.ndarray:
    """Indices of the rows brightest under each single cap and under all of them (the
    :data:`PEAK_CANDIDATES` largest of each column and of the row sums)."""
    t = min(PEAK_CANDIDATES, X.shape[0])
    cols = np.argpartition(-X, t - 1, axis=0)[:t].ravel()
    tot = np.argpartition(-X.sum(axis=1), t - 1)[:t]
    return np.union1d(cols, tot)


def discriminants(P, sw, sb, g, M, noise: CaptureNoise, classes: int, X=None, *,
                  moment=None) -> np.ndarray:
    """V (l × l'): the features C·M combined into the generalised eigenvectors of (B, A) at
    P (the frames exact, from the brightest of the rows of X), the largest
    l' = min(l, c − 1) (the others carry no between-class scatter), scaled
    so that the noisy features' within-class covariance is the identity — FDA's scaling of
    its loadings, which k-means needs (it clusters in the features' own metric). J is
    unchanged: it is the sum of these eigenvalues."""
    Q = P @ M
    A = Q.T @ sw @ Q + M.T @ np.diag(capture_variance(P, g, noise, X, moment=moment)[0]) @ M
    A = A + 1e-12 * max(np.trace(A), 1e-300) * np.eye(A.shape[0])
    B = Q.T @ sb @ Q
    vals, vecs = scipy.linalg.eigh(B, A)
    order = np.argsort(vals)[::-1][:min(A.shape[0], classes - 1)]
    return _fix_signs(vecs[:, order])


def _camera_noise(est, X, captures: int):
    """(CaptureNoise, R_ref) of an estimator's camera parameters (``full_well``,
    ``read_noise``, ``adc_bits``, ``budget``, ``r_ref``) for ``captures`` captures."""
    sensor = Sensor(full_well=est.full_well, read_noise=est.read_noise,
                    adc_bits=est.adc_bits)
    r_ref = reference_radiance(X) if est.r_ref is None else float(est.r_ref)
    return CaptureNoise.at_budget(sensor, budget=est.budget, captures=captures,
                                  r_ref=r_ref), r_ref


class PatternDesign(_Linear):
    """Patterns designed at a photon budget (module docstring), scikit-learn's API.

    Parameters: ``captures`` k; ``signed`` (± pairs, two captures each); ``class_weight``
    (``"size"`` or ``"balanced"``); the camera: ``full_well`` [e⁻], ``read_noise`` [e⁻],
    ``adc_bits``, ``budget`` [t_FW] (the total exposure, split over the k captures);
    ``r_ref`` (None: :func:`reference_radiance` of the training rows); ``projector`` (a
    :class:`~catadioptric.simulator.capture.camera.ProjectorModel`; None: ideal); ``seed``,
    ``restarts``; across instances (``fit(X, y, groups)``) and for the rarest class:
    ``instances``, ``objective``, ``instance_weight`` (:func:`criterion_terms`);
    ``relative_error`` [1]: the error of a capture that is not the camera's (projector
    drift and flicker, a model's or a simulation's error; :class:`CaptureNoise`'s
    ``relative``), which keeps the features from small differences of large captures.

    Fitted: ``patterns_`` (m × k, in [0, 1]: what the projector shows, one column per
    capture, each weight one of its levels), ``combination_`` (k × l': the features from
    the captures, M times :func:`discriminants`), ``per_instance_`` (each instance's
    criterion, with ``groups``), ``loadings_`` = patterns_·combination_
    (m × l': the features over the basis, ``transform(X) = X·loadings_``), ``objective_``,
    ``noise_``.
    """

    def __init__(self, captures: int = 2, *, signed: bool = False, class_weight: str = "size",
                 full_well: float = 1e4, read_noise: float = 8.0, adc_bits: int = 12,
                 budget: float = 1.0, r_ref: float | None = None, projector=None,
                 seed: int = 0, restarts: int = 4, instances: str = "pooled",
                 objective: str = "fisher", instance_weight: float = INSTANCE_WEIGHT,
                 relative_error: float = 0.0):
        self.captures = captures
        self.relative_error = relative_error
        self.instances = instances
        self.objective = objective
        self.instance_weight = instance_weight
        self.signed = signed
        self.class_weight = class_weight
        self.full_well = full_well
        self.read_noise = read_noise
        self.adc_bits = adc_bits
        self.budget = budget
        self.r_ref = r_ref
        self.projector = projector
        self.seed = seed
        self.restarts = restarts

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.target_tags.required = True  # designed for the classes' labels
        return tags

    def fit(self, X, y, groups=None):
        """Design for the rows X (n × m) of classes y; ``groups``: the instance of every
        row (several instances of the part: ``instances`` says how they count)."""
        from threadpoolctl import threadpool_limits
        X, y = check_X_y(X, y, dtype=np.float64)
        self.noise_, self.r_ref_ = _camera_noise(self, X, self.captures)
        rel = self.relative_error
        if not (isinstance(rel, (int, float)) and math.isfinite(rel) and 0 <= rel < 1):
            raise InputError(f"relative_error must be a number in [0, 1), got {rel!r}")
        self.noise_ = dataclasses.replace(self.noise_, relative=float(rel))
        if self.objective == "balanced_logistic":
            return self._fit_logistic(X, y)
        # one BLAS thread: L-BFGS-B's path depends on the last bits of the products, so a
        # design is the same for a seed whatever the machine's thread count
        with threadpool_limits(1):
            d = design(X, y, captures=self.captures, noise=self.noise_, signed=self.signed,
                       class_weight=self.class_weight, projector=self.projector,
                       seed=self.seed, restarts=self.restarts, groups=groups,
                       instances=self.instances, objective=self.objective,
                       instance_weight=self.instance_weight)
        self.patterns_, self.combination_ = d["patterns"], d["combination"]
        self.per_instance_ = d["per_instance"]
        self.objective_, self.starts_ = d["objective"], d["starts"]
        self.loadings_ = self.patterns_ @ self.combination_
        self.n_features_in_ = X.shape[1]
        return self


    def _fit_logistic(self, X, y):
        """``objective = balanced_logistic``: the ± pairs of :func:`logistic_loadings`, as
        the projector shows them; ``objective_`` is their noise-aware Fisher criterion
        (what the other objectives maximise), for comparison."""
        from threadpoolctl import threadpool_limits
        if not self.signed or self.captures % 2:
            raise InputError("objective balanced_logistic projects ± pairs: --signed, an "
                             "even number of captures")
        with threadpool_limits(1):
            W = logistic_loadings(X, y, self.captures // 2, seed=self.seed)
        P, M = pm_plan(W)
        P = shown(P, self.projector)
        terms, how = criterion_terms(X, y, class_weight=self.class_weight)
        self.patterns_, self.combination_ = P, M
        self.objective_ = aggregate_objective(P, terms, how, M, self.noise_, X,
                                              relaxed=False, soft=False)[0]
        self.starts_, self.per_instance_ = [], None
        self.loadings_ = P @ M
        self.n_features_in_ = X.shape[1]
        return self


class NoiseAwareFDA(_Linear):
    """FDA with S_W + N, N the capture noise of a ± projected score at the budget (module
    docstring), instead of a fixed shrinkage γ. Parameters: FDA's ``n_components`` and
    ``class_weight``, and :class:`PatternDesign`'s camera (``full_well``, ``read_noise``,
    ``adc_bits``, ``budget``, ``r_ref``); every discriminant is a ± pair, so the budget is
    split over 2·l captures. Fitted: ``classes_``, ``loadings_`` (m × l, scaled so that the
    within-class covariance of the noisy scores is the identity), ``eigenvalues_``,
    ``noise_``, ``ridge_`` (the N added, per pixel) and ``frames_`` (the mean frames of the
    ± parts that N assumes: the read noise of a part is that of the frames its brightest
    pixel needs, so N is a fixed point, found in at most :data:`FRAME_ITERATIONS` solves)."""

    def __init__(self, n_components: int | None = None, *, class_weight: str = "size",
                 full_well: float = 1e4, read_noise: float = 8.0, adc_bits: int = 12,
                 budget: float = 1.0, r_ref: float | None = None):
        self.n_components = n_components
        self.class_weight = class_weight
        self.full_well = full_well
        self.read_noise = read_noise
        self.adc_bits = adc_bits
        self.budget = budget
        self.r_ref = r_ref

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.target_tags.required = True  # Fisher's discriminants of the classes' labels
        return tags

    def fit(self, X, y):
        X, y = check_X_y(X, y, dtype=np.float64)
        classes = check_classes_of(y, "NoiseAwareFDA")[0]
        l = classes.size - 1 if self.n_components is None else self.n_components
        if not (isinstance(l, (int, np.integer)) and 1 <= l <= classes.size - 1):
            raise InputError(f"n_components must be in [1, c - 1 = {classes.size - 1}], got "
                             f"{l!r}")
        noise, r_ref = _camera_noise(self, X, 2 * int(l))
        sw, sb, g = scatter(X, y, self.class_weight)
        m = X.shape[1]
        # the read noise of a part is that of the frames its brightest pixel needs, known
        # once the loadings are: from one frame, the loadings and their parts' mean frames
        # in turn until the frames repeat (at most FRAME_ITERATIONS solves)
        frames = 1.0
        for _ in range(FRAME_ITERATIONS):
            assumed = frames
            ridge = (noise.shot * g.sum() + 2.0 * frames * noise.read) / m
            a = sw + ridge * np.eye(m)
            a += 1e-12 * np.trace(a) / m * np.eye(m)  # no noise and a singular S_W
            vals, vecs = scipy.linalg.eigh(sb, a)  # vᵀ(S_W + N)v = 1: unit noisy variance
            order = np.argsort(vals)[::-1][:l]
            W = _fix_signs(vecs[:, order])
            parts, _ = pm_plan(W)
            new = float(np.mean(noise.frames([np.max(X @ p) for p in parts.T if p.max() > 0])))
            if new == frames:
                break
            frames = new
        self.classes_ = classes
        self.eigenvalues_ = vals[order]
        self.loadings_ = W
        self.noise_, self.ridge_, self.r_ref_ = noise, float(ridge), r_ref
        self.frames_ = assumed
        self.n_features_in_ = m
        return self


__all__ = ["CaptureNoise", "INSTANCE_CRITERIA", "NoiseAwareFDA", "OBJECTIVES", "PatternDesign",
           "aggregate_objective", "capture_variance", "combination", "criterion_terms",
           "design", "discriminants", "instance_scatter", "logistic_loadings", "objective", "per_instance",
           "pm_plan", "reference_radiance", "scatter", "second_moment", "shown"]
