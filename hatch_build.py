"""Build hook: compile the look-ahead engine's kernels ahead of time into the package.

numba's ``pycc`` turns the entry points of ``toolkit/activeslam/_kernels.py`` into an
extension module that needs no numba at run time, so a fresh process starts planning
without numba's start-up (a third of a second). The module is installed inside the package,
``activeslam.<name>``, under a name made from a digest of the kernel source
(``activeslam._compiled``). If the compilation fails (no C compiler, say, or a deprecation
warning: only pycc's own pending-deprecation notice is expected), the build says so and the
wheel goes without: the engine then compiles the same kernels with numba on first use, and
``.ci/run``, which asserts that the build is the one loaded, fails.

Run as a script (``python hatch_build.py DIRECTORY``), it compiles into ``DIRECTORY``; the
hook runs it so in a subprocess, with numba's on-disk cache in a scratch directory.
"""

from __future__ import annotations

import importlib.util
import os
import shutil
import subprocess
import sys
import tempfile
import warnings
from pathlib import Path
from types import ModuleType
from typing import Any

from hatchling.builders.hooks.plugin.interface import BuildHookInterface

KERNELS = Path(__file__).resolve().parent / "toolkit" / "activeslam"

STRICT_WARNINGS = ("-W", "error::DeprecationWarning", "-W", "error::PendingDeprecationWarning")
"""Python options of the compilation: a deprecation warning fails it (and the wheel goes
without the build), so that the first one is seen, by ``.ci/run`` at the latest."""

PYCC_NOTICE = "The 'pycc' module is pending deprecation"
"""The start of the pending-deprecation warning ``numba.pycc`` gives on import."""


def _load(path: Path) -> ModuleType:
    """The module at ``path``, imported under its own name without its package."""
    name = f"_activeslam_build_{path.stem.lstrip('_')}"
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


COMPILED = _load(KERNELS / "_compiled.py")
"""``activeslam._compiled``: how a build of the kernels is named."""


def compile_kernels(directory: Path) -> Path:
    """Compile the kernels into ``directory``; the path of the extension module."""
    name = COMPILED.compiled_module_name(COMPILED.KERNEL_SOURCE.read_bytes())
    kernels = _load(KERNELS / "_kernels.py")
    from numba.core.errors import NumbaPendingDeprecationWarning

    with warnings.catch_warnings():
        # pycc is pending deprecation since numba 0.57, its replacement not released: that
        # notice, and nothing else, is expected of the build
        warnings.filterwarnings("ignore", PYCC_NOTICE, NumbaPendingDeprecationWarning)
        from numba.pycc import CC

    build = CC(name)
    build.output_dir = str(directory)
    for entry, signature in kernels.SIGNATURES.items():
        build.export(entry, signature)(getattr(kernels, entry).py_func)
    build.compile()
    (module,) = directory.glob(f"{name}.*")
    return module


class CompiledKernelsHook(BuildHookInterface):  # type: ignore[type-arg]
    """Adds the ahead-of-time kernels to the wheel, inside the package: a standard wheel
    carries them, an editable install (which imports the package from the source tree)
    puts them beside their source."""

    def initialize(self, version: str, build_data: dict[str, Any]) -> None:
        if self.target_name != "wheel":
            return
        directory = Path(self.root) / "build" / "kernels"
        directory.mkdir(parents=True, exist_ok=True)
        for stale in directory.glob(f"{COMPILED.MODULE_PREFIX}*"):
            stale.unlink()
        with tempfile.TemporaryDirectory() as cache:
            done = subprocess.run(
                [sys.executable, *STRICT_WARNINGS, __file__, str(directory)],
                env={**os.environ, "NUMBA_CACHE_DIR": cache},
                capture_output=True,
                text=True,
                check=False,
            )
        modules = list(directory.glob(f"{COMPILED.MODULE_PREFIX}*"))
        if done.returncode or len(modules) != 1:
            self.app.display_warning(
                "activeslam: the look-ahead kernels could not be compiled ahead of time; numba will "
                f"compile them on first use instead.\n{done.stderr[-2000:]}"
            )
            return
        (module,) = modules
        build_data["pure_python"] = False
        build_data["infer_tag"] = True
        if version == "editable":
            for stale in KERNELS.glob(f"{COMPILED.MODULE_PREFIX}*"):
                stale.unlink()
            shutil.copy2(module, KERNELS / module.name)
        else:
            build_data["force_include"][str(module)] = f"{KERNELS.name}/{module.name}"


if __name__ == "__main__":
    print(compile_kernels(Path(sys.argv[1])))
