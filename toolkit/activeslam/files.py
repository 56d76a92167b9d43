"""TOML documents by path or by built-in name, shared by scenarios and sweep files.

Every error names the file (or the built-in) and is raised as the caller's error class,
so a bad scenario gives a ``ScenarioError`` and a bad sweep a ``SweepError``.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from .errors import ConfigurationError


@dataclass(frozen=True)
class TomlDocument:
    """Parsed tables and where they came from."""

    tables: dict[str, Any]
    source: str
    """The file's path, or ``built-in KIND NAME``: what error messages start with."""
    name: str
    """The file's stem, or the built-in name."""
    folder: Path | None
    """The file's folder (for paths inside it), ``None`` for a built-in."""


def builtin_names(folder: str) -> list[str]:
    """Names of the ``.toml`` files shipped in ``activeslam/<folder>``."""
    files = resources.files("activeslam") / folder
    return sorted(p.name.removesuffix(".toml") for p in files.iterdir() if p.name.endswith(".toml"))


def parse_toml(text: str, source: str, error: type[ConfigurationError]) -> dict[str, Any]:
    """Tables of TOML ``text``; ``error`` naming ``source`` if it is not valid TOML."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{source}: not valid TOML: {exc}") from None


def read_builtin(folder: str, name: str, kind: str, error: type[ConfigurationError]) -> dict[str, Any]:
    """Tables of the built-in ``kind`` ``name``; ``error`` listing the built-ins if unknown."""
    known = builtin_names(folder)
    if name not in known:
        raise error(f"no built-in {kind} {name!r}; built-in: {', '.join(known)}")
    text = (resources.files("activeslam") / folder / f"{name}.toml").read_text("utf-8")
    return parse_toml(text, f"built-in {kind} {name}", error)


def read_toml(
    name_or_path: str | Path, *, folder: str, kind: str, error: type[ConfigurationError]
) -> TomlDocument:
    """A TOML file by path, or else a built-in ``kind`` from ``activeslam/<folder>`` by name."""
    path = Path(name_or_path)
    if path.is_file():
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise error(f"{path}: cannot be read: {exc}") from None
        return TomlDocument(parse_toml(text, str(path), error), str(path), path.stem, path.parent)
    name = str(name_or_path)
    known = builtin_names(folder)
    if path.is_dir():
        raise error(f"{path}: a folder, not a {kind} file; give a {kind} TOML file or a built-in name")
    if name not in known:
        raise error(
            f"{name}: no such file, and no built-in {kind} of that name; built-in: {', '.join(known)}"
        )
    return TomlDocument(read_builtin(folder, name, kind, error), f"built-in {kind} {name}", name, None)
