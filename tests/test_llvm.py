import os

import pytest

from catadioptric.simulator import _llvm


def test_finds_a_recent_libllvm():
    found = _llvm.candidates()
    assert found, "no libLLVM >= 16 found; `make test` installs karellen-llvm-core"
    assert all(_llvm._version(p) >= _llvm.MIN_VERSION for p in found)


def test_user_path_respected_and_checked(monkeypatch):
    good = _llvm.candidates()[0]
    monkeypatch.setenv(_llvm.ENV_VAR, good)
    assert _llvm.configure() == good
    monkeypatch.setenv(_llvm.ENV_VAR, "/nonexistent/libLLVM.so.99")
    with pytest.raises(_llvm.LLVMNotFoundError, match="does not exist"):
        _llvm.configure()


def test_clear_message_when_none(monkeypatch):
    monkeypatch.delenv(_llvm.ENV_VAR, raising=False)
    monkeypatch.setattr(_llvm, "candidates", lambda: [])
    with pytest.raises(_llvm.LLVMNotFoundError, match="karellen-llvm-core"):
        _llvm.configure()


def test_old_versions_are_skipped(tmp_path, monkeypatch):
    """A folder holding a libLLVM 15 (the one that crashes) and a 19: only 19 is a
    candidate; and the version parser reads both naming schemes."""
    assert _llvm._version("/usr/lib/x86_64-linux-gnu/libLLVM-15.so.1") == 15
    assert _llvm._version("/venv/lib/libLLVM.so.23.1") == 23
    (tmp_path / "libLLVM-15.so.1").write_bytes(b"")
    (tmp_path / "libLLVM.so.19.1").write_bytes(b"")
    monkeypatch.setattr(_llvm.sys, "prefix", str(tmp_path.parent))
    monkeypatch.setattr(_llvm.glob, "glob", lambda pat: [str(p) for p in tmp_path.iterdir()]
                        if pat.endswith("libLLVM*.so*") else [])
    found = _llvm.candidates()
    assert [os.path.basename(p) for p in found] == ["libLLVM.so.19.1"]


def test_the_backend_runs_on_the_library_found():
    """The library found is the one Dr.Jit loaded, and a kernel with the operations that
    crash the LLVM 14/15 backend (minimum/maximum of floats: "Cannot select … fminimum")
    compiles and runs."""
    from catadioptric.simulator.runtime import dr
    major = dr.detail.llvm_version()[0]
    assert major >= _llvm.MIN_VERSION
    assert str(major) in os.path.basename(os.environ[_llvm.ENV_VAR])
    x = dr.llvm.Float([1.0, -2.0, 3.0])
    y = dr.minimum(dr.maximum(x, -1.0), 2.0)
    assert list(y) == [1.0, -1.0, 2.0]
