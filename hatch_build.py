"""Build hook: compile the look-ahead engine's kernels ahead of time into the wheel.

numba's ``pycc`` turns the entry points of ``toolkit/activeslam/_kernels.py`` into an
extension module that needs no numba at run time, so a fresh process starts planning
without numba's start-up (a third of a second). The module is installed at the top level
under a name made from a digest of the kernel source (``activeslam._compiled``). If the
compilation fails (no C compiler, say), the build says so and the wheel goes without: the
engine then compiles the same kernels with numba on first use.

Run as a script (``python hatch_build.py DIRECTORY``), it compiles into ``DIRECTORY``; the
hook runs it so in a subprocess, with numba's on-disk cache in a scratch directory.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import tempfile
import warnings
from pathlib import Path
from types import ModuleType
from typing import Any

from hatchling.builders.hooks.plugin.interface import BuildHookInterface

KERNELS = Path(__file__).resolve().parent / "toolkit" / "activeslam"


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


def compile_kernels(directory: Path) -> Path:
    """Compile the kernels into ``directory``; the path of the extension module."""
    compiled = _load(KERNELS / "_compiled.py")
    name = compiled.compiled_module_name(compiled.KERNEL_SOURCE.read_bytes())
    kernels = _load(KERNELS / "_kernels.py")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # pycc's pending-deprecation notice
        from numba.pycc import CC

    build = CC(name)
    build.output_dir = str(directory)
    for entry, signature in kernels.SIGNATURES.items():
        build.export(entry, signature)(getattr(kernels, entry).py_func)
    build.compile()
    (module,) = directory.glob(f"{name}.*")
    return module


class CompiledKernelsHook(BuildHookInterface):  # type: ignore[type-arg]
    """Adds the ahead-of-time kernels to the wheel (standard and editable)."""

    def initialize(self, version: str, build_data: dict[str, Any]) -> None:
        if self.target_name != "wheel":
            return
        directory = Path(self.root) / "build" / "kernels"
        directory.mkdir(parents=True, exist_ok=True)
        for stale in directory.glob("_activeslam_kernels_*"):
            stale.unlink()
        with tempfile.TemporaryDirectory() as cache:
            done = subprocess.run(
                [sys.executable, __file__, str(directory)],
                env={**os.environ, "NUMBA_CACHE_DIR": cache},
                capture_output=True,
                text=True,
                check=False,
            )
        modules = list(directory.glob("_activeslam_kernels_*"))
        if done.returncode or len(modules) != 1:
            self.app.display_warning(
                "activeslam: the look-ahead kernels could not be compiled ahead of time; numba will "
                f"compile them on first use instead.\n{done.stderr[-2000:]}"
            )
            return
        (module,) = modules
        build_data["pure_python"] = False
        build_data["infer_tag"] = True
        build_data["force_include"][str(module)] = module.name
        build_data["force_include_editable"][str(module)] = module.name


if __name__ == "__main__":
    print(compile_kernels(Path(sys.argv[1])))
