"""Reading the integrators' plugin parameters (``mi.Properties``) with clear errors, and the
basis of caps they share (:class:`catadioptric.simulator.optics.patterns.BasisPatterns`).

A basis is given either *regularly* — ``m``, ``delta_deg`` and the band ``theta_min_deg`` /
``theta_max_deg`` (rings of equal solid angle, :func:`catadioptric.simulator.optics.patterns.ring_directions`) —
or *explicitly*: ``theta_deg`` and ``phi_deg`` (the cap centres: ``mi.Float`` arrays, or
strings of numbers, which keep float64 exactly: :func:`floats`) with
``delta_deg`` and the band. :func:`basis_props` writes the explicit form of any basis.
"""
from __future__ import annotations

import math

import numpy as np

from ...errors import InputError
from ...optics.patterns import BasisPatterns, ring_directions


def get(props, key, default, kind, *, plugin: str, check=None, what: str = ""):
    """``props[key]`` (or ``default``) converted by ``kind``, validated by ``check``."""
    v = props.get(key, default) if key in props else default
    try:
        v = kind(v)
    except (TypeError, ValueError):
        raise InputError(f"{plugin}: parameter {key!r} must be {what or kind.__name__}, "
                         f"got {v!r}") from None
    if check is not None and not check(v):
        raise InputError(f"{plugin}: parameter {key!r} must be {what}, got {v!r}")
    return v


def strict_bool(v) -> bool:
    """A parameter that must be a boolean (``bool("false")`` would be True): for :func:`get`."""
    if not isinstance(v, bool):
        raise TypeError(v)
    return v


def array(props, key, *, plugin: str) -> np.ndarray | None:
    """A float array parameter (``mi.Float``, or a comma-separated string), or None."""
    if key not in props:
        return None
    v = props[key]
    if isinstance(v, str):
        try:
            return np.array([float(x) for x in v.replace(",", " ").split()], dtype=np.float64)
        except ValueError:
            raise InputError(f"{plugin}: parameter {key!r} must be numbers") from None
    return np.asarray(v, dtype=np.float64).ravel()


def reject_unknown(props, *, plugin: str) -> None:
    """Raise for parameters nobody read (a misspelt key must not pass silently)."""
    left = [k for k in props.unqueried() if k not in ("type",)]
    if left:
        raise InputError(f"{plugin}: unknown parameter(s) {sorted(left)}")


def read_basis(props, *, plugin: str) -> BasisPatterns:
    """The basis from ``props`` (module docstring)."""
    def deg(key, default, lo, hi):
        return get(props, key, default, float, plugin=plugin, what=f"in [{lo}, {hi}] [deg]",
                   check=lambda v: lo <= v <= hi and math.isfinite(v))

    delta = get(props, "delta_deg", 15.0, float, plugin=plugin, what="in (0, 180) [deg]",
                check=lambda v: 0 < v < 180)
    t_lo = deg("theta_min_deg", 0.0, 0.0, 180.0)
    t_hi = deg("theta_max_deg", 90.0, 0.0, 180.0)
    if not t_lo < t_hi:
        raise InputError(f"{plugin}: theta_min_deg = {t_lo} must be < theta_max_deg = {t_hi}")
    th, ph = array(props, "theta_deg", plugin=plugin), array(props, "phi_deg", plugin=plugin)
    if th is None and ph is None:
        m = get(props, "m", 60, int, plugin=plugin, what="an integer >= 1",
                check=lambda v: v >= 1)
        theta, phi = ring_directions(m, math.radians(t_lo), math.radians(t_hi))
    else:
        if th is None or ph is None or th.size != ph.size or th.size == 0:
            raise InputError(f"{plugin}: theta_deg and phi_deg must be given together, with "
                             "the same non-zero length")
        if "m" in props and int(props["m"]) != th.size:
            raise InputError(f"{plugin}: m = {props['m']} but {th.size} directions given")
        theta, phi = np.radians(th), np.radians(ph)
    return BasisPatterns(theta, phi, math.radians(delta), math.radians(t_lo),
                         math.radians(t_hi))


def floats(values) -> str:
    """An array as the exact string form :func:`array` reads (float64 round trip)."""
    return " ".join(repr(float(v)) for v in np.ravel(values))


def basis_props(basis: BasisPatterns) -> dict:
    """Plugin parameters that give :func:`read_basis` exactly ``basis``."""
    return {"theta_deg": floats(np.degrees(basis.theta)),
            "phi_deg": floats(np.degrees(basis.phi)),
            "delta_deg": float(math.degrees(basis.delta)),
            "theta_min_deg": float(math.degrees(basis.theta_min)),
            "theta_max_deg": float(math.degrees(basis.theta_max))}
