"""Nothing left behind by an interrupt, at any moment.

A render is stopped by SIGINT, SIGTERM or SIGKILL at two moments — mid-render (the first
block of rows or pattern on disk, the next one being written) and during the final write
(the whole EXR written to its temporary file, not yet renamed) — and run again. Asserted:
an existing output is untouched until the rerun replaces it; nothing but the output and its
resumable parts is left (a handled signal removes its temporary file; after SIGKILL the
rerun removes what the killed run left); SIGINT and SIGTERM say in one line what stopped
the run and what was saved; the rerun writes the bytes of an uninterrupted run. (SIGINT
inside a Dr.Jit kernel of a per-pattern render: tests/test_bad_input.py.)

The moments are reached deterministically, not by timing: the test hook
``CATADIOPTRIC_TEST_HOLD_WRITE`` (simulator/files/io.py) makes the writer of one named file
create a flag file once its temporary file is complete and wait there for the signal.
"""
import os
import signal
import subprocess
import sys
import time

import pytest
from clirun import run_cli, run_subprocess

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# per method: the command, the name of the second piece's file, the number of pieces
METHODS = {
    "one-pass": (["--method", "one-pass", "--rows-per-part", "8"], "rows_00008_00016.npy",
                 3, "blocks of rows"),
    "per-pattern": (["--method", "per-pattern"], "00001.npy", 12, "patterns"),
}
BASE = ["render", "--patterns", "basis:12", "--delta", "25", "--res", "24", "--spp", "4",
        "--seed", "3", "--rung", "distant", "--quiet"]
EXIT = {signal.SIGINT: 130, signal.SIGTERM: 143, signal.SIGKILL: -signal.SIGKILL}


def _args(method):
    return BASE + METHODS[method][0]


def _cli(*args):
    return run_subprocess(*args, timeout=600)


@pytest.fixture(scope="module")
def references(tmp_path_factory):
    """Each method's uninterrupted output (bytes)."""
    out = {}
    for method in METHODS:
        path = tmp_path_factory.mktemp("ref") / "ref.exr"
        r = _cli(*_args(method), "--out", str(path))
        assert r.returncode == 0, r.stderr
        out[method] = path.read_bytes()
    return out


def _stop_at(args, out, hold_name, sig, flag):
    """Run ``args --out out`` until the writer of ``hold_name`` holds (its temporary file
    complete), send ``sig``; returns (exit status, stderr)."""
    if os.path.exists(flag):
        os.unlink(flag)
    env = {**os.environ, "CATADIOPTRIC_TEST_HOLD_WRITE": f"{hold_name}={flag}"}
    proc = subprocess.Popen([sys.executable, "-m", "catadioptric.cli", *args, "--out", str(out)],
                            cwd=ROOT, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 300
    while not os.path.exists(flag):
        assert proc.poll() is None, f"the run ended before the hold: {proc.stderr.read()}"
        assert time.monotonic() < deadline, "the run never reached the hold"
        time.sleep(0.02)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    return proc.returncode, err


def _temps(folder):
    return sorted(n for n in os.listdir(folder) if ".tmp" in n)


@pytest.mark.parametrize("method, sig", [("per-pattern", signal.SIGKILL),
                                         ("one-pass", signal.SIGINT),
                                         ("one-pass", signal.SIGTERM),
                                         ("one-pass", signal.SIGKILL)],
                         ids=["per-pattern-SIGKILL", "one-pass-SIGINT", "one-pass-SIGTERM",
                              "one-pass-SIGKILL"])
def test_interrupt_mid_render_and_during_the_final_write(tmp_path, references, method, sig):
    work = tmp_path / "work"
    work.mkdir()
    out = work / "run.exr"
    parts = work / "run.exr.parts"
    flag = str(tmp_path / "holding")
    out.write_bytes(b"an earlier output")  # must survive every interrupted run
    _, second, total, unit = METHODS[method]
    handled = sig != signal.SIGKILL
    name = signal.Signals(sig).name

    # 1. mid-render: the first piece on disk, the second being written
    rc, err = _stop_at(_args(method), out, second, sig, flag)
    assert rc == EXIT[sig], err
    assert out.read_bytes() == b"an earlier output"
    assert sorted(os.listdir(work)) == ["run.exr", "run.exr.parts"]
    pieces = sorted(n for n in os.listdir(parts) if n.endswith(".npy") and ".tmp" not in n)
    assert len(pieces) == 1
    if handled:
        assert _temps(parts) == []  # the piece being written was removed
        assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
        assert f"stopped by {name}" in err and f"1 of {total} {unit} saved" in err
        assert "run the same command again to resume" in err
    else:
        assert len(_temps(parts)) == 1  # SIGKILL: the killed writer's file, for the rerun

    # 2. the rerun, stopped during the final write (the EXR complete in its temporary file)
    rc, err = _stop_at(_args(method), out, "run.exr", sig, flag)
    assert rc == EXIT[sig], err
    assert out.read_bytes() == b"an earlier output"
    assert _temps(parts) == []  # the rerun removed the stale piece
    if handled:
        assert sorted(os.listdir(work)) == ["run.exr", "run.exr.parts"]
        assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
        assert f"stopped by {name}" in err and f"all {total} {unit} saved" in err
    else:
        assert len(_temps(work)) == 1  # the partial EXR of the killed writer

    # 3. the rerun to the end: the bytes of an uninterrupted run, nothing else left
    r = _cli(*_args(method), "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert out.read_bytes() == references[method]
    assert sorted(os.listdir(work)) == ["run.exr"]


def test_device_rung_any_block_size_and_resume_after_sigkill(tmp_path):
    """The default board's default rung (auto → the device: per block of rows, the beam's
    pass and the walk's pass at spp/4, each seeded by the render's seed): the same bytes in
    blocks of 8 rows as in one block, and after a SIGKILL with the first block on disk the
    rerun writes the bytes of the uninterrupted run and leaves nothing else."""
    args = ["render", "--patterns", "basis:12", "--delta", "25", "--res", "24", "--spp", "8",
            "--seed", "3", "--method", "one-pass", "--quiet"]
    whole, blocks = tmp_path / "whole.exr", tmp_path / "blocks.exr"
    for path, rows in ((whole, "24"), (blocks, "8")):  # in this process: no signal here
        r = run_cli(*args, "--rows-per-part", rows, "--out", path)
        assert r.returncode == 0, r.stderr
    assert whole.read_bytes() == blocks.read_bytes()
    work = tmp_path / "work"
    work.mkdir()
    out = work / "run.exr"
    rc, err = _stop_at(args + ["--rows-per-part", "8"], out, "rows_00008_00016.npy",
                       signal.SIGKILL, str(tmp_path / "holding"))
    assert rc == -signal.SIGKILL, err
    assert not out.exists()
    r = run_cli(*args, "--rows-per-part", "8", "--out", out)
    assert r.returncode == 0, r.stderr
    assert out.read_bytes() == whole.read_bytes()
    assert sorted(os.listdir(work)) == ["run.exr"]
