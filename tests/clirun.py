"""``catadioptric …`` for the tests: in this process, or in a fresh one.

A fresh interpreter pays for its imports (Mitsuba, Dr.Jit, scikit-learn, SciPy, matplotlib,
trimesh: 5–8 s of CPU per heavy command on a 2 GHz Xeon) and for its scene's meshes again;
the suite ran ≈ 40 heavy commands that way. :func:`run_cli` runs the command's ``main`` in
the test process instead, with what it writes captured at the file-descriptor level (so
the C++ writers are in it as they would be from a subprocess: Mitsuba's log lines on
stdout, Dr.Jit's on stderr).

Use :func:`run_subprocess` where the process is the point: signals and interrupts,
byte-identical output across processes, an import that must not happen, Ray (whose
workers and global state must not live in the test process), a changed environment, and
errors that must be one line of stderr including what a fresh interpreter prints at start
and exit. :func:`run_cli` refuses the commands that would leave state behind (``--variant``,
``mitsuba``, ``sweep`` without ``--serial``). ``CATADIOPTRIC_TESTS_SUBPROCESS=1`` makes it
start a subprocess instead (to read a crash's output: a C++ abort in process ends pytest).
"""
from __future__ import annotations

import contextlib
import ctypes
import io
import os
import signal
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
    libc.fflush(None)  # nothing written before the block counts as the command's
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


def _fresh_interpreter_filters():
    """The warning filters of ``python -m catadioptric.cli`` (Python's defaults, with the
    command's module as ``__main__``)."""
    warnings.resetwarnings()
    for category in (ResourceWarning, ImportWarning, PendingDeprecationWarning,
                     DeprecationWarning):
        warnings.simplefilter("ignore", category)
    warnings.filterwarnings("default", category=DeprecationWarning,
                            module=r"catadioptric\.cli$")
    for option in sys.warnoptions:  # -W / PYTHONWARNINGS, which a subprocess inherits
        warnings._setoption(option)


def _refuse_stateful(argv):
    if "--variant" in argv or (argv and argv[0] == "mitsuba"):
        raise ValueError(f"run_cli{tuple(argv)}: changes Mitsuba's variant or sys.argv for "
                         "good; use run_subprocess")
    if argv and argv[0] == "sweep" and "--serial" not in argv:
        raise ValueError(f"run_cli{tuple(argv)}: would start Ray in the test process; use "
                         "run_subprocess")


def run_cli(*args) -> subprocess.CompletedProcess:
    """``catadioptric ARGS`` in this process (cwd: the repository; cwd, ``os.environ`` and
    ``sys.argv`` restored afterwards): exit status, stdout and stderr as
    :func:`run_subprocess` gives them. Python's own writes come first in each stream, then
    the warnings a fresh interpreter would show, then the C/C++ writes (the order between
    them is not kept; the tests look for lines, not their interleaving). A SIGINT or SIGTERM
    that arrives while the command runs stops the command (its exit status, as from a
    subprocess) and is then raised again here, so that it stops the test session too."""
    argv = [str(a) for a in args]
    if os.environ.get("CATADIOPTRIC_TESTS_SUBPROCESS") == "1":
        return run_subprocess(*argv)
    _refuse_stateful(argv)
    from catadioptric.output import progress
    from catadioptric.cli import main
    out, err = io.StringIO(), io.StringIO()
    cwd, environ, sys_argv = os.getcwd(), dict(os.environ), list(sys.argv)
    code = 1
    try:
        with _fd_captured() as native:
            try:
                os.chdir(ROOT)
                with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err), \
                        warnings.catch_warnings(record=True) as caught:
                    _fresh_interpreter_filters()
                    try:
                        code = main(argv)
                    except SystemExit as e:  # argparse's usage errors, --help
                        if e.code is None or isinstance(e.code, int):
                            code = e.code or 0
                        else:  # sys.exit("message"): printed, status 1
                            err.write(f"{e.code}\n")
                            code = 1
                for w in caught:  # on stderr, as a subprocess prints them
                    err.write(warnings.formatwarning(w.message, w.category, w.filename,
                                                     w.lineno, w.line))
            finally:
                os.chdir(cwd)
                sys.argv[:] = sys_argv
                for key in set(os.environ) - set(environ):
                    del os.environ[key]
                for key, value in environ.items():
                    if os.environ.get(key) != value:
                        os.environ[key] = value
    except BaseException as e:
        e.add_note(f"output of catadioptric {' '.join(argv)} so far:\n{out.getvalue()}"
                   f"{err.getvalue()}")
        raise
    c_out, c_err = native()
    sig = progress.interrupt_signal()
    if sig:  # the test process itself was interrupted: stop the session as well
        progress._interrupted = 0
        signal.raise_signal(sig)
    return subprocess.CompletedProcess(["catadioptric", *argv], int(code or 0),
                                       out.getvalue() + c_out, err.getvalue() + c_err)
