"""The guard against a stale numba cache (reference_dem/__init__.py).

numba invalidates a cached kernel only when its own file changes, while the kernel carries the
compiled code of the kernels it calls from other modules: after an edit of contact_block.py the
integrator's cached step kept the old contact kernel (session 22). The guard hashes every module
of the package and drops the whole on-disk cache when the hash moves.
"""

from pathlib import Path

import reference_dem
from reference_dem import _invalidate_stale_numba_cache, _kernel_sources


def _plant_cache(pkg: Path) -> list[Path]:
    files = []
    for d in (pkg / "__pycache__", pkg / "sub" / "__pycache__"):
        d.mkdir(parents=True, exist_ok=True)
        for name in ("k.f-1.py311.nbi", "k.f-1.py311.1.nbc"):
            (d / name).write_bytes(b"x")
            files.append(d / name)
    return files


def test_cache_goes_when_any_module_changes_and_stays_otherwise(tmp_path):
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "a.py").write_text("X = 1\n")
    (pkg / "sub" / "b.py").write_text("Y = 2\n")
    (pkg / "notes.nbi").write_bytes(b"not a cache")  # outside __pycache__: never touched

    planted = _plant_cache(pkg)
    assert _invalidate_stale_numba_cache(pkg)  # no stamp yet: whatever is there is dropped
    assert not any(f.exists() for f in planted)
    assert (pkg / "notes.nbi").exists()

    planted = _plant_cache(pkg)
    assert not _invalidate_stale_numba_cache(pkg)  # nothing changed: the cache stays
    assert all(f.exists() for f in planted)

    (pkg / "sub" / "b.py").write_text("Y = 3\n")  # a constant in another module
    assert _invalidate_stale_numba_cache(pkg)
    assert not any(f.exists() for f in planted)

    planted = _plant_cache(pkg)
    (pkg / "sub" / "c.py").write_text("Z = 0\n")  # a new module
    assert _invalidate_stale_numba_cache(pkg)
    assert not any(f.exists() for f in planted)


def test_every_kernel_module_of_the_package_is_hashed():
    # a hand-kept list of modules missed contact_block.py when it was added (session 21)
    here = Path(reference_dem.__file__).parent
    hashed = set(_kernel_sources(here))
    kernels = {f for f in here.rglob("*.py") if b"@njit" in f.read_bytes()}
    assert here / "contact_block.py" in kernels
    assert kernels <= hashed
    assert here / "arrays.py" in hashed  # constants the kernels freeze in
