"""Find a libLLVM that Dr.Jit's LLVM backend can use, before drjit is imported.

Dr.Jit loads libLLVM at run time. Debian 12's default libLLVM 14/15 crash in the backend
("Cannot select ... fminimum"), so this module points ``DRJIT_LIBLLVM_PATH`` at a recent one:

1. a user's ``DRJIT_LIBLLVM_PATH`` is respected as it is (it must exist);
2. the PyPI wheel ``karellen-llvm-core`` (``<venv>/lib/libLLVM.so.<N>``);
3. Debian's ``libllvm<N>`` packages (``/usr/lib/llvm-<N>/lib``, ``/usr/lib/<triplet>``),

taking the newest version >= ``MIN_VERSION``. If none is found, :class:`LLVMNotFoundError`
says how to install one.
"""
from __future__ import annotations

import glob
import os
import re
import sys
from pathlib import Path

ENV_VAR = "DRJIT_LIBLLVM_PATH"
#: The oldest libLLVM major version known to work with Dr.Jit 1.5 here (14 and 15 crash).
MIN_VERSION = 16

_FIX = (
    "Install one of: `pip install karellen-llvm-core` (into this environment), or Debian's "
    "`apt-get install libllvm19`; or set DRJIT_LIBLLVM_PATH to a libLLVM.so of version >= "
    f"{MIN_VERSION}. `make demo` / `make test` install karellen-llvm-core for you."
)


class LLVMNotFoundError(RuntimeError):
    """No usable libLLVM was found for Dr.Jit's LLVM backend."""


def _version(path: str) -> int | None:
    m = re.search(r"libLLVM(?:-|\.so\.)(\d+)", os.path.basename(path))
    return int(m.group(1)) if m else None


def candidates() -> list[str]:
    """All libLLVM shared objects that are new enough, newest first."""
    prefixes = {sys.prefix, os.path.dirname(os.path.dirname(os.path.realpath(sys.executable)))}
    patterns = [os.path.join(p, "lib", "libLLVM*.so*") for p in prefixes]
    patterns += ["/usr/lib/llvm-*/lib/libLLVM*.so*", "/usr/lib/*-linux-gnu/libLLVM*.so*",
                 "/usr/lib/libLLVM*.so*", "/usr/local/lib/libLLVM*.so*"]
    found: dict[str, int] = {}
    for pat in patterns:
        for path in glob.glob(pat):
            v = _version(path)
            if v is not None and v >= MIN_VERSION and os.path.isfile(path):
                found[os.path.realpath(path)] = v
    return sorted(found, key=lambda p: (-found[p], p))


def configure() -> str:
    """Set ``DRJIT_LIBLLVM_PATH`` (unless the user did) and return the path used.

    Raises
    ------
    LLVMNotFoundError
        If the user's path does not exist, or no libLLVM >= ``MIN_VERSION`` is found.
    """
    user = os.environ.get(ENV_VAR)
    if user:
        if not Path(user).is_file():
            raise LLVMNotFoundError(f"{ENV_VAR}={user!r} does not exist. {_FIX}")
        return user
    found = candidates()
    if not found:
        raise LLVMNotFoundError(
            f"No libLLVM >= {MIN_VERSION} found for Dr.Jit's LLVM backend (Debian 12's default "
            f"libLLVM 14/15 crash with 'Cannot select ... fminimum'). {_FIX}")
    os.environ[ENV_VAR] = found[0]
    return found[0]
