
import pytest

from simulator import _llvm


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


def test_old_versions_are_skipped():
    assert _llvm._version("/usr/lib/x86_64-linux-gnu/libLLVM-15.so.1") == 15
    assert _llvm._version("/venv/lib/libLLVM.so.23.1") == 23
    assert 15 < _llvm.MIN_VERSION
