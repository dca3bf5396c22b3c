"""Mitsuba/Dr.Jit start-up: libLLVM discovery and variant selection.

Every module that needs Mitsuba imports it through here (``from catadioptric.simulator.runtime import mi, dr``)
so that ``DRJIT_LIBLLVM_PATH`` is set before drjit loads and one variant is active.
"""
from __future__ import annotations

import os

from . import _llvm
from .errors import InputError

#: Variants this project renders with: grayscale imaging (the paper's camera is monochrome).
SUPPORTED_VARIANTS = ("llvm_ad_mono", "cuda_ad_mono")

if "drjit" not in __import__("sys").modules:
    try:
        _llvm.configure()
    except _llvm.LLVMNotFoundError:
        # A CUDA machine may not need LLVM; the error is raised in set_variant() if it does.
        if not os.environ.get("CATADIOPTRIC_VARIANT", "").startswith("cuda"):
            raise

import drjit as dr  # noqa: E402
import mitsuba as mi  # noqa: E402


def default_variant() -> str:
    """``cuda_ad_mono`` where a CUDA GPU is usable, else ``llvm_ad_mono``.

    ``CATADIOPTRIC_VARIANT`` overrides the choice.
    """
    env = os.environ.get("CATADIOPTRIC_VARIANT")
    if env:
        return env
    try:
        if dr.has_backend(dr.JitBackend.CUDA):
            return "cuda_ad_mono"
    except Exception:  # pragma: no cover - backend probing may fail on odd drivers
        pass
    return "llvm_ad_mono"


def set_variant(name: str | None = None) -> str:
    """Activate a Mitsuba variant (default: :func:`default_variant`) and return its name."""
    name = name or default_variant()
    if name not in SUPPORTED_VARIANTS:
        raise InputError(f"variant must be one of {SUPPORTED_VARIANTS}, got {name!r}")
    if mi.variant() != name:
        try:
            mi.set_variant(name)
        except Exception as e:  # e.g. cuda_ad_mono without a CUDA driver
            raise InputError(f"cannot use Mitsuba variant {name!r}: {e}") from None
    return name


#: (plugin name, variant) pairs registered by :func:`register_bsdf`.
_REGISTERED: set[tuple[str, str]] = set()


def bsdf_registered(name: str) -> bool:
    """Whether :func:`register_bsdf` registered the BSDF plugin ``name`` for the active
    variant (a plugin's class derives from that variant's ``mi.BSDF``)."""
    return (name, mi.variant()) in _REGISTERED


def register_bsdf(name: str, cls) -> str:
    """Register the Python BSDF class ``cls`` as Mitsuba plugin ``name`` for the active
    variant; return ``name``."""
    mi.register_bsdf(name, lambda props: cls(props))
    _REGISTERED.add((name, mi.variant()))
    return name


set_variant()

__all__ = ["mi", "dr", "set_variant", "default_variant", "SUPPORTED_VARIANTS",
           "bsdf_registered", "register_bsdf"]
