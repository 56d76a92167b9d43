"""The built-in plugins of activeslam, registered through the same hooks as any other."""
