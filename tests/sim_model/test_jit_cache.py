"""numba's cache must not outlive the sources it was compiled from (``sim_model._jit``).

numba checks only a function's own file, so an integrator cached before ``dynamics.py``
changed would keep the old equations (seen: a hard-coded foot radius in the constraint
rows did not reach ``integrators/fast.py``). ``_drop_stale_cache`` deletes the cache when
any compiled source changes."""

from __future__ import annotations

from sim_model import _jit


def _fake_package(tmp_path):
    root = tmp_path / "sim_model"
    (root / "integrators" / "__pycache__").mkdir(parents=True)
    (root / "__pycache__").mkdir()
    (root / "dynamics.py").write_text("from sim_model._jit import jit\n@jit\ndef f(): return 1\n")
    (root / "integrators" / "fast.py").write_text("from sim_model._jit import jit\n")
    (root / "report.py").write_text("print('not compiled')\n")
    cached = [root / "integrators" / "__pycache__" / "fast.f-1.py311.nbi",
              root / "integrators" / "__pycache__" / "fast.f-1.py311.1.nbc",
              root / "__pycache__" / "dynamics.f-3.py311.nbi"]  # fmt: skip
    return root, cached


def _touch(files):
    for f in files:
        f.write_bytes(b"x")


def test_cache_is_dropped_when_a_compiled_source_changes(tmp_path, monkeypatch):
    root, cached = _fake_package(tmp_path)
    monkeypatch.setattr(_jit, "_ROOT", root)
    monkeypatch.setattr(_jit, "_STAMP", root / "__pycache__" / "numba-sources.sha256")
    _jit._drop_stale_cache()  # first import: no stamp yet, nothing cached to lose
    _touch(cached)
    _jit._drop_stale_cache()  # same sources: the cache stays
    assert all(f.exists() for f in cached)
    (root / "report.py").write_text("print('changed, but not compiled')\n")
    _jit._drop_stale_cache()
    assert all(f.exists() for f in cached)
    # the file numba does not check for the integrator's sake
    (root / "dynamics.py").write_text("from sim_model._jit import jit\n@jit\ndef f(): return 2\n")
    _jit._drop_stale_cache()
    assert not any(f.exists() for f in cached)
    _touch(cached)
    _jit._drop_stale_cache()  # rebuilt from the new sources: kept again
    assert all(f.exists() for f in cached)


def test_the_real_stamp_matches_the_sources():
    assert _jit._STAMP.read_text().strip() == _jit._compiled_sources_digest()
