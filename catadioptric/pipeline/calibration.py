"""The device as built, fitted to captures of a calibration target (``catadioptric
calibrate``).

A scene file says what the software assumes (``[device] focal_length_mm``, ``[optics]
mirror_alpha``, ``[projector] gamma``, where the objects lie); the device as built differs
from it. What it differs by is fitted here from what its camera captured:

- the **projector's γ** from a *ramp*: captures of the uniform pattern shown at requested
  levels v (its projector images made for the assumed γ), whose mean over the scored pixels
  is a·v^(γ_true/γ) (:class:`~catadioptric.simulator.capture.camera.ProjectorModel`: drive
  v^(1/γ), emitted drive^γ_true); a straight line in log–log, fitted by least squares, no
  rendering;
- the **mirror's focal length** (``true_focal_length_mm``), its **roughness**
  (``true_mirror_alpha``) and the target's **offset** across the axis [mm] and **tilt**
  about x and y through F [deg], with the captured basis series: least squares over the
  simulator (scipy's ``least_squares``, trust-region reflective, the Jacobian by forward
  differences of one step of :data:`UNKNOWNS` each),
  each evaluation a one-pass basis series of the target with those values (the fitted γ
  included, exact in one pass: :meth:`DeviceLight.integrator_props`), at the captures'
  size, the same seed every time (common random numbers: the objective is smooth in the
  values where the renders' noise would otherwise hide a step). The residuals are per
  pixel and cap, (C − g·S)/c̄_j with c̄_j cap j's mean captured value over the field;
  the **gain** g (the camera's sensitivity, the projector's power, the exposure) is solved
  in closed form at each evaluation (variable projection).

The standard errors are those of the fit, s²(JᵀJ)⁻¹ with s² the residuals' mean square:
they count the captures' noise and the simulation's as if independent from pixel to pixel,
so they are a floor; the tests state the measured errors beside them.
"""
from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from catadioptric.simulator.errors import InputError

#: name → (what, unit, the optimiser's scale, the lower and upper bound as functions of the
#: assumed scene). The scale is one step of the forward differences (in that unit): large
#: enough that the renders' common samples keep the difference smooth.
UNKNOWNS = {
    "focal_length_mm": ("the mirror's focal length as built", "mm", 0.25,
                        lambda c: (0.9 * c.device.focal_length_mm,
                                   1.1 * c.device.focal_length_mm)),
    "mirror_alpha": ("the mirror's GGX roughness as built", "1", 0.01,
                     lambda c: (0.02, 0.8)),
    "offset_x_mm": ("the target's offset from F along x", "mm", 0.05, lambda c: (-2.0, 2.0)),
    "offset_y_mm": ("the target's offset from F along y", "mm", 0.05, lambda c: (-2.0, 2.0)),
    "tilt_x_deg": ("the target's tilt about x through F", "deg", 0.25, lambda c: (-5.0, 5.0)),
    "tilt_y_deg": ("the target's tilt about y through F", "deg", 0.25, lambda c: (-5.0, 5.0)),
}
#: The coarse grid (relative to the assumed value) whose best point starts the local fit:
#: the residuals have more than one minimum along the valley where f and α trade against
#: each other and the gain (measured on the target at 32²: from the assumed values the
#: local fit stopped at f −0.9 %, α +28 % of the truth; a grid of 5 × 4 let the first
#: trial of benchmarks/calibration.py end 0.19 mm off in f, this one 0.09 mm)
GRID = {"focal_length_mm": np.linspace(0.96, 1.04, 9),
        "mirror_alpha": np.array([0.6, 0.8, 1.0, 1.25, 1.5, 1.8])}
#: ``--fit`` groups → their unknowns
GROUPS = {"f": ("focal_length_mm",), "alpha": ("mirror_alpha",),
          "offset": ("offset_x_mm", "offset_y_mm"), "tilt": ("tilt_x_deg", "tilt_y_deg")}
POSE = ("offset_x_mm", "offset_y_mm", "tilt_x_deg", "tilt_y_deg")


def parse_fit(spec: str) -> tuple[str, ...]:
    """``f,alpha,offset,tilt`` (any of them) → the unknowns, in :data:`UNKNOWNS` order."""
    names = [s.strip() for s in str(spec).split(",") if s.strip()]
    bad = [n for n in names if n not in GROUPS]
    if bad or not names:
        raise InputError(f"--fit {spec!r}: give some of {', '.join(GROUPS)}, comma-separated")
    chosen = {u for n in names for u in GROUPS[n]}
    return tuple(u for u in UNKNOWNS if u in chosen)


def nominal(cfg) -> dict:
    """The values the scene assumes: its f and α, no offset, no tilt."""
    return {"focal_length_mm": float(cfg.device.focal_length_mm),
            "mirror_alpha": float(cfg.optics.mirror_alpha),
            **{k: 0.0 for k in POSE}}


def pose_matrix(*, offset_x_mm=0.0, offset_y_mm=0.0, tilt_x_deg=0.0, tilt_y_deg=0.0):
    """The 4×4 pose of the target composed after its transform: tilted about x, then about
    y (both through F), then shifted across the axis [mm] (a scene file's transform)."""
    from catadioptric.scenes.objects import transform_matrix
    return transform_matrix({"rotate_deg": [tilt_x_deg, tilt_y_deg, 0.0],
                             "translate_mm": [offset_x_mm, offset_y_mm, 0.0]})


def posed(cfg, pose: np.ndarray):
    """The scene ``cfg`` with every [[object]] entry moved by ``pose`` (a mesh scene only)."""
    from catadioptric.scenes.objects import composed_transform
    if cfg.object["kind"] != "meshes":
        raise InputError("calibrate: the target's offset and tilt are fitted for [[object]] "
                         f"scenes; this scene's object is [{cfg.object['kind']}] (fit f,alpha)")
    objects = [{**o, "transform": composed_transform(o, pose)} for o in cfg.object["objects"]]
    return dataclasses.replace(cfg, object={**cfg.object, "objects": objects})


def as_built(cfg, values: dict, *, gamma: float | None = None):
    """The scene ``cfg`` as built with ``values`` (names of :data:`UNKNOWNS`; the others
    stay as assumed) and the projector's true γ."""
    v = {**nominal(cfg), **values}
    f0, a0 = cfg.device.focal_length_mm, cfg.optics.mirror_alpha
    out = cfg.replace(
        where="calibrate",
        device={"true_focal_length_mm": v["focal_length_mm"]
                if v["focal_length_mm"] != f0 else None},
        optics={"true_mirror_alpha": v["mirror_alpha"] if v["mirror_alpha"] != a0 else None},
        projector={"true_gamma": gamma} if gamma is not None else {})
    if any(v[k] for k in POSE):
        out = posed(out, pose_matrix(**{k: v[k] for k in POSE}))
    return out


class Simulation:
    """The one-pass basis series of the scene as built with some values: ``(m, H, W)``
    float64 radiance [W/(sr·m²)] relative, the same seed and samples for every call (and
    each values' render kept: the optimiser asks again)."""

    def __init__(self, cfg, *, spp: int, seed: int = 1, gamma: float | None = None):
        from catadioptric.pipeline.rung import resolve_rung
        self.cfg, _ = resolve_rung(cfg, quiet=True)
        if self.cfg.render.rung not in ("device",):
            raise InputError("calibrate fits the device: the scene's rung must be the device "
                             f"rung ([render] rung = device), not {self.cfg.render.rung!r}")
        # what is fitted must not be given already (a true γ may be, where no ramp fits it)
        given = {"[device] true_focal_length_mm": self.cfg.device.true_focal_length_mm,
                 "[optics] true_mirror_alpha": self.cfg.optics.true_mirror_alpha,
                 "[projector] true_gamma": self.cfg.projector.true_gamma if gamma is not None
                 else None}
        built = [k for k, v in given.items() if v is not None]
        if built:
            raise InputError(f"calibrate fits the device as built: give the scene as its "
                             f"software assumes it, without {', '.join(built)}")
        self.spp, self.seed, self.gamma = int(spp), int(seed), gamma
        self.calls, self.seconds = 0, 0.0
        self._kept: dict = {}

    def __call__(self, values: dict) -> np.ndarray:
        from catadioptric.pipeline.renderers import Renderers
        from catadioptric.pipeline.series import DemoSettings
        from catadioptric.pipeline.setup import build_setup
        key = tuple(sorted((k, round(float(v), 12)) for k, v in values.items()))
        if key not in self._kept:
            t0 = time.perf_counter()
            cfg = as_built(self.cfg, values, gamma=self.gamma)
            setup = build_setup(cfg)
            G = Renderers(setup, DemoSettings.from_scene(cfg)).series(
                self.seed, self.spp).render_basis()
            if len(self._kept) > 8:  # the last few: a Jacobian's base and its steps
                self._kept.pop(next(iter(self._kept)))
            self._kept[key] = np.asarray(G, np.float64)
            self.calls += 1
            self.seconds += time.perf_counter() - t0
        return self._kept[key]


def fit_gamma(levels, signals, *, gamma: float) -> dict:
    """The projector's true γ from a ramp: ``signals`` (the captured mean under the uniform
    pattern requested at ``levels`` in (0, 1]) = a·level^(γ_true/γ). Least squares of
    ln signal on ln level; returns γ_true, its SE, the exponent and the residuals' RMS."""
    v, s = np.asarray(levels, float), np.asarray(signals, float)
    if v.size < 2 or np.unique(v).size < 2:
        raise InputError("--ramp: at least two different levels are needed to fit γ")
    if np.any(v <= 0) or np.any(v > 1):
        raise InputError("--ramp: levels must be in (0, 1]")
    if np.any(s <= 0):
        raise InputError(f"--ramp: the capture at level {v[np.argmax(s <= 0)]:g} is not above "
                         "the dark frame")
    x, y = np.log(v), np.log(s)
    A = np.stack([x, np.ones_like(x)], 1)
    coef, *_ = np.linalg.lstsq(A, y, rcond=None)
    r = y - A @ coef
    dof = max(v.size - 2, 1)
    cov = np.linalg.inv(A.T @ A) * float(r @ r) / dof
    k = float(coef[0])
    return {"true_gamma": k * gamma, "se": math.sqrt(max(cov[0, 0], 0.0)) * gamma,
            "exponent": k, "assumed_gamma": gamma, "rms_log_residual": float(np.sqrt(np.mean(r * r))),
            "levels": [float(a) for a in v], "signals": [float(a) for a in s]}


def fit_device(C, cfg, *, unknowns, spp: int, seed: int = 1, gamma: float | None = None,
               max_evaluations: int = 60, log=lambda *a: None) -> dict:
    """The unknowns of the device as built from the captured basis series ``C`` (m, H, W)
    of the target ``cfg`` (module docstring). Returns the values, their SE, the gain, the
    residuals' RMS at the assumed values and at the fit, the evaluations and seconds."""
    from scipy.optimize import least_squares
    C = np.asarray(C, np.float64)
    sim = Simulation(cfg, spp=spp, seed=seed, gamma=gamma)
    if C.shape[1] != sim.cfg.camera.resolution or C.shape[1] != C.shape[2]:
        raise InputError(f"the captures are {C.shape[2]}×{C.shape[1]} px; the scene's camera "
                         f"renders {sim.cfg.camera.resolution}² (set [camera] resolution)")
    start = nominal(sim.cfg)
    names = tuple(unknowns)
    scale = np.array([UNKNOWNS[n][2] for n in names])
    lo, hi = zip(*(UNKNOWNS[n][3](sim.cfg) for n in names))
    x0 = np.array([start[n] for n in names])
    S0 = sim({})
    if S0.shape != C.shape:
        raise InputError(f"the captures hold {C.shape[0]} caps; the scene's basis "
                         f"{S0.shape[0]} (set [basis] m and delta_deg as captured)")
    norm = C.mean((1, 2))[:, None, None]
    if np.any(norm <= 0):
        raise InputError(f"the captures of cap(s) {np.flatnonzero(norm.ravel() <= 0)[:10]} "
                         "are dark: nothing to fit")

    def residuals(u, keep=None):
        x = x0 + u * scale
        S = sim(dict(zip(names, x)))
        s, c = S / norm, C / norm
        g = float(np.sum(c * s) / max(np.sum(s * s), 1e-300))
        if keep is not None:
            keep["gain"] = g
        return (c - g * s).ravel()

    t0 = time.perf_counter()
    r0 = residuals(np.zeros(len(names)))
    lb, ub = (np.array(lo) - x0) / scale, (np.array(hi) - x0) / scale
    u_start = np.zeros(len(names))
    grid = [(n, GRID[n]) for n in names if n in GRID]
    if grid:  # the best point of a coarse grid over f and α starts the local fit
        best = float(r0 @ r0)
        for point in np.array(np.meshgrid(*[g for _, g in grid], indexing="ij")).reshape(
                len(grid), -1).T:
            u = np.zeros(len(names))
            for (n, _), rel in zip(grid, point):
                i = names.index(n)
                u[i] = np.clip((x0[i] * rel - x0[i]) / scale[i], lb[i], ub[i])
            r = residuals(u)
            if float(r @ r) < best:
                best, u_start = float(r @ r), u
        x_start = dict(zip(names, x0 + u_start * scale))
        log(f"  the grid over {', '.join(n for n, _ in grid)}: {sim.calls} renders, start "
            + ", ".join(f"{n} = {x_start[n]:.4g}" for n, _ in grid))

    def jacobian(u):  # forward differences of one scale step each (toward the inside)
        base = residuals(u)
        cols = []
        for i in range(len(names)):
            h = 1.0 if u[i] + 1.0 <= ub[i] else -1.0
            du = np.zeros_like(u)
            du[i] = h
            cols.append((residuals(u + du) - base) / h)
        return np.stack(cols, 1)

    res = least_squares(residuals, u_start, jac=jacobian, bounds=(lb, ub),
                        method="trf", x_scale=1.0, max_nfev=max_evaluations, xtol=1e-6,
                        ftol=1e-9, gtol=1e-9)
    keep: dict = {}
    r = residuals(res.x, keep)
    J = jacobian(res.x)
    dof = max(r.size - len(names), 1)
    s2 = float(r @ r) / dof
    try:
        cov = np.linalg.inv(J.T @ J) * s2
        se = np.sqrt(np.maximum(np.diag(cov), 0.0)) * scale
    except np.linalg.LinAlgError:
        se = np.full(len(names), np.nan)
    x = x0 + res.x * scale
    log(f"  {sim.calls} renders, {time.perf_counter() - t0:.0f} s; residual RMS "
        f"{np.sqrt(np.mean(r0 ** 2)):.4f} → {np.sqrt(np.mean(r ** 2)):.4f}")
    return {"values": {n: float(v) for n, v in zip(names, x)},
            "se": {n: float(v) for n, v in zip(names, se)},
            "assumed": {n: float(start[n]) for n in names},
            "units": {n: UNKNOWNS[n][1] for n in names},
            "gain": keep["gain"], "rms_assumed": float(np.sqrt(np.mean(r0 ** 2))),
            "rms_fitted": float(np.sqrt(np.mean(r ** 2))), "renders": sim.calls,
            "render_seconds": sim.seconds, "evaluations": int(res.nfev),
            "status": res.message, "spp": int(spp), "seed": int(seed),
            "se_note": "s²(JᵀJ)⁻¹: residuals taken as independent per pixel (a floor)"}


__all__ = ["UNKNOWNS", "GROUPS", "parse_fit", "nominal", "pose_matrix", "posed", "as_built",
           "Simulation", "fit_gamma", "fit_device"]
