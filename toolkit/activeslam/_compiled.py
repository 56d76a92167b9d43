"""The ahead-of-time build of the engine's kernels, and how to find it.

The build (``hatch_build.py``) compiles :mod:`activeslam._kernels` with numba's ``pycc``
into an extension module that needs no numba at run time, so a fresh process pays no
compiler start-up. It is installed inside the package, beside the kernel source (by an
editable install into the source tree), and named by a digest of the kernel source it was
built from: after the source changes, the old build is simply not found, and the engine
falls back to numba's just-in-time compilation of the current source. This module imports
nothing of activeslam, so that the build can load it by path.
"""

from __future__ import annotations

import hashlib
import importlib
from pathlib import Path
from types import ModuleType

KERNEL_SOURCE = Path(__file__).with_name("_kernels.py")
"""The kernels' source file."""


MODULE_PREFIX = "_activeslam_kernels_"
"""How the name of every build of the kernels starts."""


def compiled_module_name(source: bytes) -> str:
    """Name of the extension module built from the kernel source ``source``."""
    return MODULE_PREFIX + hashlib.sha256(source).hexdigest()[:16]


def ahead_of_time_kernels() -> ModuleType | None:
    """The extension module built from the current kernel source, or ``None`` if none is
    installed in the package."""
    try:
        return importlib.import_module(f".{compiled_module_name(KERNEL_SOURCE.read_bytes())}", __package__)
    except ImportError:
        return None
