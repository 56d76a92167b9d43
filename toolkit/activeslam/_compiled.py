"""The ahead-of-time build of the engine's kernels, and how to find it.

The build (``hatch_build.py``) compiles :mod:`activeslam._kernels` with numba's ``pycc``
into an extension module that needs no numba at run time, so a fresh process pays no
compiler start-up. It is installed inside the package, beside the kernel source (by an
editable install into the source tree), and named by a digest of the kernel source it was
built from: after the source changes, the old build is simply not found, and the engine
falls back to numba's just-in-time compilation of the current source, and says so once,
with why (:func:`why_just_in_time`). A build that is not whole (:func:`truncation`) is not
loaded: loading it would end the process with ``SIGBUS``. This module imports nothing of
activeslam when it is imported, so that the build can load it by path.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import struct
import sys
from functools import cache
from importlib.machinery import EXTENSION_SUFFIXES
from pathlib import Path
from types import ModuleType

KERNEL_SOURCE = Path(__file__).with_name("_kernels.py")
"""The kernels' source file."""
PACKAGE_FOLDER = KERNEL_SOURCE.parent
"""Where the build is installed."""


MODULE_PREFIX = "_activeslam_kernels_"
"""How the name of every build of the kernels starts."""


def compiled_module_name(source: bytes) -> str:
    """Name of the extension module built from the kernel source ``source``."""
    return MODULE_PREFIX + hashlib.sha256(source).hexdigest()[:16]


def _builds(folder: Path, name: str = "") -> list[Path]:
    """The extension modules in ``folder`` whose name starts with :data:`MODULE_PREFIX`
    (``name``: only that build's)."""
    stem = name or MODULE_PREFIX
    return sorted(
        p
        for p in folder.glob(f"{stem}*")
        if any(p.name.endswith(s) for s in EXTENSION_SUFFIXES) and (not name or p.name.split(".")[0] == name)
    )


def truncation(path: Path) -> str | None:
    """Why the ELF file at ``path`` is not whole (a copy cut short, a disk that filled):
    shorter than its own headers say. Loading such a file maps pages past its end, which
    ends the process with ``SIGBUS``; this reads only its headers. ``None`` for a whole
    file, and for a file that is not ELF (macOS, Windows: the import decides)."""
    with path.open("rb") as file:
        header = file.read(64)
        size = path.stat().st_size
        if not header.startswith(b"\x7fELF"):
            return None
        if len(header) < 52:
            return f"{size} bytes, not even a whole ELF header"
        wide, order = header[4] == 2, "<" if header[5] == 1 else ">"
        if wide:
            if len(header) < 64:
                return f"{size} bytes, not even a whole ELF header"
            phoff, shoff = struct.unpack_from(order + "QQ", header, 32)
            phsize, phnum, shsize, shnum = struct.unpack_from(order + "HHHH", header, 54)
        else:
            phoff, shoff = struct.unpack_from(order + "II", header, 28)
            phsize, phnum, shsize, shnum = struct.unpack_from(order + "HHHH", header, 42)
        reach = max(shoff + shsize * shnum, phoff + phsize * phnum)
        if reach <= size:
            file.seek(phoff)
            table = file.read(phsize * phnum)
            for i in range(phnum):
                offset, filesize = struct.unpack_from(
                    order + ("8xQ16xQ" if wide else "4xI8xI"), table, i * phsize
                )
                reach = max(reach, offset + filesize)
    return None if reach <= size else f"{size} bytes, its headers reach byte {reach}"


def _load(path: Path, name: str) -> ModuleType | None:
    """The extension module at ``path`` imported as ``name``, unless it is not whole
    (:func:`truncation`) or does not import."""
    if truncation(path) is not None:
        return None
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        return None
    try:
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    except ImportError:
        return None
    sys.modules[name] = module
    return module


def ahead_of_time_kernels(folder: Path = PACKAGE_FOLDER) -> ModuleType | None:
    """The extension module built from the current kernel source, or ``None`` if none is
    installed in ``folder`` (the package), or the one there is damaged (:func:`truncation`)
    or does not import."""
    name = compiled_module_name(KERNEL_SOURCE.read_bytes())
    found = _builds(folder, name)
    if not found:
        return None
    return _load(found[0], f"{__package__}.{name}" if folder == PACKAGE_FOLDER else name)


def why_just_in_time(folder: Path = PACKAGE_FOLDER) -> str:
    """Why the engine compiles its kernels just in time: what :func:`ahead_of_time_kernels`
    found in ``folder`` (the package)."""
    name = compiled_module_name(KERNEL_SOURCE.read_bytes())
    found = _builds(folder, name)
    if found:
        damage = truncation(found[0])
        return f"the build {found[0].name} is damaged ({damage or 'it does not import'})"
    others = _builds(folder)
    if others:
        return f"the build installed ({others[0].name}) is of another version of _kernels.py"
    return "no build is installed (it is made at install and needs a C compiler)"


def kernels_in_use(folder: Path = PACKAGE_FOLDER) -> str:
    """Which kernels the engine loads, in words (``activeslam --version``), found without
    loading them."""
    name = compiled_module_name(KERNEL_SOURCE.read_bytes())
    found = _builds(folder, name)
    if found and truncation(found[0]) is None:
        return f"ahead-of-time build {found[0].name}"
    return f"numba's just-in-time compilation ({why_just_in_time(folder)})"


@cache
def just_in_time_kernels() -> ModuleType:
    """``activeslam._kernels``, compiled by numba on first call, with a warning (once a
    process) that says why and what it costs."""
    import warnings

    from .errors import ActiveSlamWarning

    warnings.warn(
        f"the look-ahead kernels are compiled just in time: {why_just_in_time()}; the first "
        "search of each process takes seconds longer (reinstall activeslam to build them)",
        ActiveSlamWarning,
        stacklevel=2,
    )
    return importlib.import_module("._kernels", __package__)
