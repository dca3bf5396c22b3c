"""``catadioptric …`` for the tests: in this process, or in a fresh one.

A fresh interpreter pays for its imports (Mitsuba, Dr.Jit, scikit-learn, SciPy, matplotlib,
trimesh: 5–8 s of CPU per heavy command on a 2 GHz Xeon) and for its scene's meshes again;
the suite ran ≈ 40 heavy commands that way. :func:`run_cli` runs the command's ``main`` in
the test process instead, with what it writes captured at the file-descriptor level (so
Mitsuba's and Dr.Jit's C++ log lines are in ``stderr`` as they would be from a subprocess).

Use :func:`run_subprocess` where the process is the point: signals and interrupts,
byte-identical output across processes, an import that must not happen, Ray (whose
workers and global state must not live in the test process), a changed environment.
"""
from __future__ import annotations

import contextlib
import ctypes
import io
import os
import subprocess
import sys
import tempfile
import warnings

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def run_subprocess(*args, timeout=900, **kw) -> subprocess.CompletedProcess:
    """``python -m catadioptric.cli ARGS`` in a new interpreter (cwd: the repository)."""
    return subprocess.run([sys.executable, "-m", "catadioptric.cli", *map(str, args)],
                          cwd=ROOT, capture_output=True, text=True, timeout=timeout, **kw)


@contextlib.contextmanager
def _fd_captured():
    """Point file descriptors 1 and 2 at temporary files for the block (C and C++ writers
    included); yields a function returning (stdout, stderr) text once the block ends."""
    libc = ctypes.CDLL(None)
    sys.stdout.flush()
    sys.stderr.flush()
    files = [tempfile.TemporaryFile(), tempfile.TemporaryFile()]
    saved = [os.dup(1), os.dup(2)]
    text = {}
    try:
        os.dup2(files[0].fileno(), 1)
        os.dup2(files[1].fileno(), 2)
        yield lambda: (text["out"], text["err"])
    finally:
        libc.fflush(None)
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in saved:
            os.close(fd)
        for f, key in zip(files, ("out", "err")):
            f.seek(0)
            text[key] = f.read().decode("utf-8", errors="replace")
            f.close()


def run_cli(*args) -> subprocess.CompletedProcess:
    """``catadioptric ARGS`` in this process (cwd: the repository, restored afterwards):
    exit status, stdout and stderr as :func:`run_subprocess` gives them. Python's own
    writes come first in each stream, then Python's warnings (shown once per place, as in a
    fresh interpreter, whatever pytest's filters), then the C/C++ writes (the order between
    them is not kept; the tests look for lines, not their interleaving)."""
    from catadioptric.cli import main
    argv = [str(a) for a in args]
    out, err = io.StringIO(), io.StringIO()
    cwd = os.getcwd()
    with _fd_captured() as native:
        try:
            os.chdir(ROOT)
            with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err), \
                    warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("default")  # what a fresh interpreter shows
                try:
                    code = main(argv)
                except SystemExit as e:  # argparse's usage errors, --help
                    code = e.code if isinstance(e.code, int) else (0 if e.code is None else 1)
            for w in caught:  # on stderr, as a subprocess would print them
                err.write(warnings.formatwarning(w.message, w.category, w.filename, w.lineno,
                                                 w.line))
        finally:
            os.chdir(cwd)
    c_out, c_err = native()
    return subprocess.CompletedProcess(["catadioptric", *argv], int(code or 0),
                                       out.getvalue() + c_out, err.getvalue() + c_err)
