"""Value checks at the boundary: each check takes a value and returns ``None`` when it is
acceptable, else what the value must be (for a one-line error naming the key).

Every number that reaches the simulator from a file passes one of these: finite, in a
stated range (no key accepts 10³⁰), of the right type (``True`` is not a number, ``1.0`` is
not a seed). :func:`check_fields` applies a table of them and raises
:class:`~catadioptric.simulator.errors.InputError` naming the first bad key.
"""
from __future__ import annotations

import math
from typing import Callable

from .errors import InputError

Check = Callable[[object], "str | None"]

#: Mitsuba's conductor presets (``roughconductor``/``conductor`` ``material``), Mitsuba 3.
MITSUBA_CONDUCTORS = (
    "none", "a-C", "Ag", "Al", "AlAs", "AlAs_palik", "AlSb", "AlSb_palik", "Au", "Be", "Cr",
    "CsI", "Cu", "Cu_palik", "Cu2O", "CuO", "d-C", "Hg", "HgTe", "Ir", "K", "Li", "MgO",
    "Mo", "Na_palik", "Nb", "Ni_palik", "Rh", "Se", "SiC", "SnTe", "Ta", "Te", "ThF4",
    "TiC", "TiN", "TiO2", "VC", "V_palik", "VN", "W")

#: Seeds are integers in [0, 2⁶³): what NumPy's generators and the sample streams take.
SEED_MAX = (1 << 63) - 1


def is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def is_num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def int_in(lo: int, hi: int) -> Check:
    def check(v):
        return None if is_int(v) and lo <= v <= hi else f"an integer in [{lo}, {hi}]"
    return check


def seed() -> Check:
    def check(v):
        return None if is_int(v) and 0 <= v <= SEED_MAX else "an integer in [0, 2^63)"
    return check


def _range_text(lo, hi, open_lo, open_hi) -> str:
    parts = []
    if lo is not None:
        parts.append(f"> {lo:g}" if open_lo else f">= {lo:g}")
    if hi is not None:
        parts.append(f"< {hi:g}" if open_hi else f"<= {hi:g}")
    return "a finite number" + (" " + " and ".join(parts) if parts else "")


def num(lo: float | None = None, hi: float | None = None, *, open_lo: bool = False,
        open_hi: bool = False, optional: bool = False) -> Check:
    def check(v):
        if optional and v is None:
            return None
        ok = is_num(v) and (lo is None or (v > lo if open_lo else v >= lo)) and (
            hi is None or (v < hi if open_hi else v <= hi))
        return None if ok else _range_text(lo, hi, open_lo, open_hi)
    return check


def num_list(lo: float, hi: float, *, n: int | None = None, open_lo: bool = False,
             max_len: int = 64) -> Check:
    def check(v):
        one = num(lo, hi, open_lo=open_lo)
        ok = (isinstance(v, (list, tuple)) and (len(v) == n if n is not None
                                                else len(v) <= max_len)
              and all(one(e) is None for e in v))
        count = f"{n} " if n is not None else f"at most {max_len} "
        return None if ok else f"a list of {count}numbers, each {_range_text(lo, hi, open_lo, False)[2:]}"
    return check


def num_pair(lo: float, hi: float, *, open_lo: bool = False) -> Check:
    """Two numbers (low, high) in range with low ≤ high."""
    def check(v):
        msg = num_list(lo, hi, n=2, open_lo=open_lo)(v)
        if msg is None and v[0] > v[1]:
            msg = "a pair [low, high] with low <= high"
        return msg
    return check


def one_of(*choices) -> Check:
    def check(v):
        return None if isinstance(v, (str, int, float)) and not isinstance(v, bool) and \
            v in choices else f"one of {list(choices)}"
    return check


def boolean() -> Check:
    def check(v):
        return None if isinstance(v, bool) else "true or false"
    return check


def text(*, nonempty: bool = True, max_len: int = 10_000) -> Check:
    def check(v):
        ok = isinstance(v, str) and (v or not nonempty) and len(v) <= max_len
        return None if ok else ("a non-empty string" if nonempty else "a string")
    return check


def check_fields(values: dict, table: dict[str, Check], where: str) -> None:
    """Apply ``table`` (key → check) to the keys of ``values`` that it names; raise
    ``InputError("<where> <key> = <value>: must be <what>")`` for the first bad one."""
    for key, check in table.items():
        if key not in values:
            continue
        msg = check(values[key])
        if msg:
            raise InputError(f"{where + ' ' if where else ''}{key} = {values[key]!r}: must "
                             f"be {msg}")
