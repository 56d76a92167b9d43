"""An example third-party activeslam plugin: a beam-search planner."""

from .beam import BeamSearch

__all__ = ["BeamSearch"]
