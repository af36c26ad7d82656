from .entry import cli

__all__ = ["cli"]
