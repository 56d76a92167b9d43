"""Tools for testing activeslam components: hypothesis strategies (``strategies``)."""
