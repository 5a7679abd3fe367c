"""The installed walker-rig version: what a session, a recording and a prediction cache key
say they were made with.

``importlib.metadata`` is imported when asked, not with the module: ``rig validate`` never
asks, and must not pay for it.
"""

from __future__ import annotations

UNKNOWN = "0+unknown"
"""The version of a checkout that is not installed (no package metadata)."""


def software_version() -> str:
    """walker-rig's installed version, or ``UNKNOWN``."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("walker-rig")
    except PackageNotFoundError:
        return UNKNOWN
