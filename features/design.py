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
    (0: one frame whatever the peak). All 0: no noise."""

    shot: float = 0.0
    read: float = 0.0
    frames_per_radiance: float = 0.0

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


def capture_variance(P, g, noise: CaptureNoise, X=None, *, relaxed: bool = False):
    """(D, peak, active): the mean noise variance over the pixels of each capture of P
    (m × k), D_j = shot·ḡᵀp_j + n_j·read, n_j the frames of its brightest pixel among the
    rows of X (n × m; None: one frame each), and what the gradient needs: the index of that
    pixel per capture and whether its frames grow with it (relaxed n_j > 1)."""
    k = P.shape[1]
    n, idx, active = np.ones(k), None, np.zeros(k, bool)
    if X is not None and noise.frames_per_radiance > 0:
        C = X @ P
        idx = np.argmax(C, axis=0)
        peak = C[idx, np.arange(k)]
        n = noise.frames(peak, relaxed=relaxed)
        active = peak * noise.frames_per_radiance > 1.0
    return noise.shot * (g @ P) + noise.read * n, idx, active


def objective(P, sw, sb, g, M, noise: CaptureNoise, X=None, *, relaxed: bool = True,
              ridge: float = 1e-12):
    """(J, ∂J/∂P): the noise-aware Fisher criterion of patterns P (m × k) and its gradient
    (module docstring). X (n × m, or None): the pixels whose brightest one sets each
    capture's frames; ``relaxed``: their count without the ceiling (continuous in P, what
    the optimiser maximises; the ceiling's steps have no gradient). ``ridge`` (relative to
    tr A) keeps A invertible when the noise is off and a feature vanishes."""
    Q = P @ M
    d, idx, active = capture_variance(P, g, noise, X, relaxed=relaxed)
    A = Q.T @ sw @ Q + M.T @ np.diag(d) @ M
    A = A + ridge * max(np.trace(A), 1e-300) * np.eye(A.shape[0])
    B = Q.T @ sb @ Q
    Ai = np.linalg.inv(A)
    J = float(np.trace(Ai @ B))
    K = Ai @ B @ Ai
    dD = np.diag(M @ K @ M.T)  # −∂J/∂D_jj
    grad = 2.0 * (sb @ Q @ Ai - sw @ Q @ K) @ M.T
    grad -= noise.shot * np.outer(g, dD)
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
           maxiter: int = 500) -> dict:
    """Maximise J over P ∈ [0, 1]^{m×k} (module docstring), each capture's frames from its
    brightest pixel among the rows of X (relaxed, without the ceiling, while optimising).
    ``projector`` (a :class:`~catadioptric.simulator.capture.camera.ProjectorModel`, None:
    ideal): the optimum is shown through it (cap-level, as stability's map (b): every
    projector pixel of a cap shows the cap's weight through the model), and the
    combination and J are those of what it shows. Returns ``patterns`` (m × k: what the
    projector shows, each weight one of its levels), ``combination`` (k × l': M times
    :func:`discriminants`, the captures' features), ``objective`` J (exact frames) and
    ``starts``: J (relaxed) from every start."""
    if not np.all(np.isfinite(np.asarray(X, dtype=np.float64))):
        raise InputError("the series holds non-finite values")
    X, y = check_X_y(X, y, dtype=np.float64)
    sw, sb, g = scatter(X, y, class_weight)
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

    def f(v):
        J, G = objective(v.reshape(m, k), sw, sb, g, M, noise, cand[0])
        return -J, -G.ravel()

    def run(P0):
        """L-BFGS-B from P0 over the candidate rows, then (the frames depending on the
        brightest pixel) the check over every row: a capture whose brightest pixel lies
        outside the candidates and needs more than one frame adds it, and the run goes on
        from there. Returns the optimum and its relaxed J over every row."""
        for _ in range(PEAK_ROUNDS):
            r = scipy.optimize.minimize(f, P0, jac=True, method="L-BFGS-B",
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
        return r.x, objective(r.x.reshape(m, k), sw, sb, g, M, noise, X)[0]
    best, best_J, results = None, -np.inf, []
    for P0 in _starts(X, y, captures, signed, rng, restarts):
        x, J = run(P0.ravel())
        results.append(float(J))
        if np.isfinite(J) and (best is None or J > best_J):
            best, best_J = x, J
    if best is None:
        raise InputError("the design's criterion is not finite from any start (no light, "
                         "or no noise and no within-class variance)")
    P = shown(best.reshape(m, k), projector)
    J = objective(P, sw, sb, g, M, noise, X, relaxed=False)[0]
    return {"patterns": P, "combination": M @ discriminants(P, sw, sb, g, M, noise,
                                                          np.unique(y).size, X),
            "objective": J, "starts": results}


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


def discriminants(P, sw, sb, g, M, noise: CaptureNoise, classes: int, X=None) -> np.ndarray:
    """V (l × l'): the features C·M combined into the generalised eigenvectors of (B, A) at
    P (the frames exact, from the brightest of the rows of X), the largest
    l' = min(l, c − 1) (the others carry no between-class scatter), scaled
    so that the noisy features' within-class covariance is the identity — FDA's scaling of
    its loadings, which k-means needs (it clusters in the features' own metric). J is
    unchanged: it is the sum of these eigenvalues."""
    Q = P @ M
    A = Q.T @ sw @ Q + M.T @ np.diag(capture_variance(P, g, noise, X)[0]) @ M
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
    ``restarts``.

    Fitted: ``patterns_`` (m × k, in [0, 1]: what the projector shows, one column per
    capture, each weight one of its levels), ``combination_`` (k × l': the features from
    the captures, M times :func:`discriminants`), ``loadings_`` = patterns_·combination_
    (m × l': the features over the basis, ``transform(X) = X·loadings_``), ``objective_``,
    ``noise_``.
    """

    def __init__(self, captures: int = 2, *, signed: bool = False, class_weight: str = "size",
                 full_well: float = 1e4, read_noise: float = 8.0, adc_bits: int = 12,
                 budget: float = 1.0, r_ref: float | None = None, projector=None,
                 seed: int = 0, restarts: int = 4):
        self.captures = captures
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

    def fit(self, X, y):
        from threadpoolctl import threadpool_limits
        X, y = check_X_y(X, y, dtype=np.float64)
        self.noise_, self.r_ref_ = _camera_noise(self, X, self.captures)
        # one BLAS thread: L-BFGS-B's path depends on the last bits of the products, so a
        # design is the same for a seed whatever the machine's thread count
        with threadpool_limits(1):
            d = design(X, y, captures=self.captures, noise=self.noise_, signed=self.signed,
                       class_weight=self.class_weight, projector=self.projector,
                       seed=self.seed, restarts=self.restarts)
        self.patterns_, self.combination_ = d["patterns"], d["combination"]
        self.objective_, self.starts_ = d["objective"], d["starts"]
        self.loadings_ = self.patterns_ @ self.combination_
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


__all__ = ["CaptureNoise", "NoiseAwareFDA", "PatternDesign", "capture_variance", "combination",
           "design", "discriminants", "objective", "pm_plan", "reference_radiance", "scatter",
           "shown"]
