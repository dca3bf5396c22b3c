"""Output paths checked before any work starts: one clear error naming the path."""
from __future__ import annotations

import os

from catadioptric.simulator.errors import InputError


def _writable_folder(folder: str, what: str) -> None:
    probe = folder
    while probe and not os.path.exists(probe):
        parent = os.path.dirname(probe)
        if parent == probe:
            break
        probe = parent
    probe = probe or "."
    if not os.path.isdir(probe):
        raise InputError(f"{what}: {probe} is not a folder")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise InputError(f"{what}: {probe} is not writable")


def check_output_file(path: str, *, suffix: str, what: str) -> str:
    """A file to be written atomically: the right extension, not an existing folder, in a
    folder that exists or can be made, and is writable. Returns the path."""
    if not path or not path.endswith(suffix):
        raise InputError(f"{what} must name a {suffix} file, got {path!r}")
    if os.path.isdir(path):
        raise InputError(f"{what}: {path} is an existing folder, not a {suffix} file")
    _writable_folder(os.path.dirname(os.path.abspath(path)), what)
    return path


def check_output_dir(path: str, *, what: str) -> str:
    """A folder for outputs: not an existing file, creatable and writable."""
    if not path:
        raise InputError(f"{what} must name a folder")
    if os.path.exists(path) and not os.path.isdir(path):
        raise InputError(f"{what}: {path} is an existing file, not a folder")
    _writable_folder(os.path.abspath(path), what)
    return path
