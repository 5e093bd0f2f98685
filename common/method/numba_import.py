"""Importing a module of numba kernels, where numba may be missing or its cache unwritable.

One place for what every area with compiled kernels needs (the stereo, the planner's
search): numba missing gives None (the caller runs its numpy or OpenCV path, said once
in the log); a cache numba cannot write beside the package (a read-only install) is moved
to a per-user temporary directory and the import tried again.
"""

from __future__ import annotations

import importlib
import logging
import os
import sys
from types import ModuleType

__all__ = ["import_kernels"]

log = logging.getLogger(__name__)


def import_kernels(module: str, fallback: str) -> ModuleType | None:
    """The kernels module ``module`` (compiled or loaded from numba's cache), or None
    without numba (logged: ``fallback`` says what runs instead)."""
    try:
        import numba  # noqa: F401  (fails fast when numba is missing)
    except ImportError as exc:
        log.warning("numba unavailable (%s): %s", exc, fallback)
        return None
    try:
        return importlib.import_module(module)
    except RuntimeError as exc:  # "cannot cache function ...: no locator available"
        if "cache" not in str(exc):
            raise
        _use_temporary_numba_cache()
        sys.modules.pop(module, None)
        return importlib.import_module(module)


def _use_temporary_numba_cache() -> None:
    import tempfile

    from numba.core import config

    path = os.path.join(tempfile.gettempdir(), f"stereonav-numba-{os.getuid()}")
    os.makedirs(path, mode=0o700, exist_ok=True)
    config.CACHE_DIR = path  # type: ignore[attr-defined]  # numba's config is dynamic
    log.info("numba cache: package and user cache dirs not writable, using %s", path)
