"""Atomic file output: write to a temporary file in the target folder, then rename."""
from __future__ import annotations

import contextlib
import json
import os
import re
import tempfile
import time

import numpy as np


#: Test hook (deterministic interrupt tests): ``"<name>=<flag file>"``. When a file whose
#: name ends with ``<name>`` is written, :func:`atomic_path` creates ``<flag file>`` once the
#: temporary file is complete and waits (≤ 10 min) before the rename, so that a test can
#: send a signal exactly "during the final write". Unset in normal use.
HOLD_ENV = "CATADIOPTRIC_TEST_HOLD_WRITE"


def _temp_prefix(path: str) -> str:
    return "." + os.path.basename(path) + "."


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's live process
        return True
    return True


_TEMP = re.compile(r"^\.(?P<base>.+)\.(?P<pid>\d+)\.[A-Za-z0-9_]{8}\.tmp")


def remove_stale_temps(path: str | os.PathLike, *, folder: bool = False) -> list[str]:
    """Remove the temporary files that an earlier, killed writer left (``.<name>.<pid>.
    <random>.tmp…`` whose process is gone: SIGKILL, power loss): those of the file ``path``,
    or with ``folder`` every one in the folder ``path``. A live writer's temporary file is
    left alone. Returns the removed paths."""
    path = os.fspath(path)
    where = os.path.abspath(path) if folder else os.path.dirname(os.path.abspath(path))
    removed = []
    try:
        names = os.listdir(where)
    except OSError:
        return removed
    for name in names:
        m = _TEMP.match(name)
        if not m or (not folder and m["base"] != os.path.basename(path)):
            continue
        if _pid_alive(int(m["pid"])):
            continue
        try:
            os.unlink(os.path.join(where, name))
            removed.append(os.path.join(where, name))
        except OSError:
            pass
    return removed


def _hold(path: str) -> None:
    spec = os.environ.get(HOLD_ENV)
    if not spec or "=" not in spec:
        return
    name, flag = spec.split("=", 1)
    if not path.endswith(name):
        return
    with open(flag, "w") as f:
        f.write(str(os.getpid()))
    deadline = time.monotonic() + 600
    while time.monotonic() < deadline:  # a signal's handler raises out of this sleep
        time.sleep(0.05)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, suffix: str = ""):
    """Yield a temporary path next to ``path``; rename it onto ``path`` if the block succeeds.

    The temporary name keeps ``suffix`` (e.g. ``.png``) so that writers that pick a format from
    the extension still work, and carries this process's id: a rerun removes what a killed
    writer of the same file left (:func:`remove_stale_temps`). On error or an interrupt
    (Ctrl-C, SIGTERM: both raise in this process) the temporary file is removed and ``path``
    is untouched.
    """
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    remove_stale_temps(path)
    fd, tmp = tempfile.mkstemp(prefix=f"{_temp_prefix(path)}{os.getpid()}.",
                               suffix=".tmp" + suffix, dir=folder)
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    try:
        yield tmp
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the usual permissions
        fd = os.open(tmp, os.O_RDONLY)  # on disk before the rename (power loss, not only kill)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        _hold(path)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def write_json(path, obj) -> None:
    """Write ``obj`` as indented JSON, atomically."""
    with atomic_path(path) as tmp:
        with open(tmp, "w") as f:
            json.dump(obj, f, indent=2, sort_keys=False, default=_jsonable)
            f.write("\n")


def _jsonable(x):
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")


def write_npz(path, **arrays) -> None:
    """Write a compressed ``.npz`` atomically."""
    with atomic_path(path, suffix=".npz") as tmp:
        with open(tmp, "wb") as f:  # a file object: numpy would append ".npz" to a name
            np.savez_compressed(f, **arrays)
