"""The engine's OpenMP settings: the worker waits actively, for a bounded spin, before it sleeps
(see reference_dem/__init__.py for the measurements behind it), unless the user set otherwise."""

import os
import subprocess
import sys

KEYS = ("OMP_WAIT_POLICY", "GOMP_SPINCOUNT")


def _run(code, **env_set):
    env = {k: v for k, v in os.environ.items() if k not in KEYS + ("OMP_DISPLAY_ENV",)}
    env.update(env_set)
    return subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                          check=True)


def test_import_sets_an_active_bounded_wait_unless_the_user_did():
    code = ("import os, reference_dem; "
            "print(os.environ['OMP_WAIT_POLICY'], os.environ['GOMP_SPINCOUNT'])")
    assert _run(code).stdout.strip() == "ACTIVE 10000000"
    assert _run(code, GOMP_SPINCOUNT="123", OMP_WAIT_POLICY="PASSIVE").stdout.strip() == \
        "PASSIVE 123"


def test_the_openmp_runtime_reads_them():
    """What libgomp itself reports when numba loads it (OMP_DISPLAY_ENV): the settings reach
    the runtime when reference_dem is imported before the first parallel launch."""
    code = "import reference_dem, numba; numba.set_num_threads(1)"
    err = _run(code, OMP_DISPLAY_ENV="VERBOSE").stderr
    assert "OMP_WAIT_POLICY = 'ACTIVE'" in err, err
    assert "GOMP_SPINCOUNT = '10000000'" in err, err
