"""Small helpers shared by the tests: the conformance kit's own, so there is one implementation."""

from __future__ import annotations

from activeslam.testing.numerics import is_psd

__all__ = ["is_psd"]
