"""The engine's OpenMP settings: a bounded spin before a worker sleeps (see
reference_dem/__init__.py for the measurements behind it)."""

import os
import subprocess
import sys


def test_import_sets_a_bounded_openmp_spin_unless_the_user_did():
    code = "import os, reference_dem; print(os.environ['GOMP_SPINCOUNT'])"
    env = {k: v for k, v in os.environ.items() if k != "GOMP_SPINCOUNT"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "10000"
    env["GOMP_SPINCOUNT"] = "123"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "123"
