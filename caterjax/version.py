"""The installed caterjax version (for provenance in result files and `--version`)."""

from __future__ import annotations

import importlib.metadata


def version() -> str:
    """The installed distribution's version, 'unknown' when not installed."""
    try:
        return importlib.metadata.version("caterjax")
    except importlib.metadata.PackageNotFoundError:
        return "unknown"
