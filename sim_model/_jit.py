"""One place for the numba options every compiled physics function uses.

numba's on-disk cache checks only the file a function is defined in: the integrator
(``integrators/fast.py``) keeps its cached machine code, with the old equations compiled
in, after ``dynamics.py`` changes. So the cache is dropped here whenever any compiled
source (or ``params.py``, whose indices are compiled in as constants) differs from the
one it was built from: an edited model is never run stale.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

from numba import njit

_ROOT = Path(__file__).resolve().parent
"""sim_model/; its sibling drivers/ holds the virtual robot's compiled plant."""
_STAMP = _ROOT / "__pycache__" / "numba-sources.sha256"


def _packages() -> list[Path]:
    return [d for d in (_ROOT, _ROOT.parent / "drivers") if d.is_dir()]


def _compiled_sources_digest() -> str:
    h = hashlib.sha256()
    for pkg in _packages():
        for f in sorted(pkg.rglob("*.py")):
            text = f.read_bytes()
            if f.name == "params.py" or b"sim_model._jit import jit" in text:
                h.update(str(f.relative_to(pkg.parent)).encode() + b"\0" + text)
    return h.hexdigest()


def _drop_stale_cache() -> None:
    """Delete the cached compiled functions if the sources changed since they were built."""
    try:
        digest = _compiled_sources_digest()
        if _STAMP.exists() and _STAMP.read_text().strip() == digest:
            return
        for pkg in _packages():
            for pattern in ("*.nbi", "*.nbc"):
                for f in pkg.rglob(f"__pycache__/{pattern}"):
                    f.unlink(missing_ok=True)
        _STAMP.parent.mkdir(exist_ok=True)
        _STAMP.write_text(digest + "\n")
    except OSError:  # a read-only install: numba then caches elsewhere or not at all
        pass


_drop_stale_cache()

#: cache: compile once per machine, not once per process (Monte Carlo workers);
#: error_model="numpy": no Python-style ZeroDivisionError checks in hot loops.
jit = njit(cache=True, error_model="numpy")
