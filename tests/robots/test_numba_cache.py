"""Where numba keeps the compiled kernels: in the user's cache (`FDI_CACHE_DIR`/numba, ~/.cache/fdi/numba),
not beside the sources in the checkout, unless NUMBA_CACHE_DIR says otherwise."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from fdi.robots import compiled

ROOT = Path(__file__).parents[2]


@pytest.mark.slow  # a fresh interpreter importing torch and numba
def test_numba_caches_the_kernels_under_fdi_cache_dir(tmp_path):
    code = "from fdi.robots import compiled; compiled.kernels(); from numba.core import config; print(config.CACHE_DIR)"
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "XDG_CACHE_HOME")}
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True,
                         env={**env, "PYTHONPATH": str(ROOT), "FDI_CACHE_DIR": str(tmp_path / "fdi")})
    assert out.stdout.strip() == str(tmp_path / "fdi" / "numba")


@pytest.mark.parametrize("env, expected", [({"XDG_CACHE_HOME": "xdg"}, "xdg/fdi/numba"),
                                           ({"FDI_CACHE_DIR": "fdi", "NUMBA_CACHE_DIR": "mine"}, "mine")])
def test_the_cache_directory_set_before_numba_is_imported(monkeypatch, tmp_path, env, expected):
    for name in ("NUMBA_CACHE_DIR", "FDI_CACHE_DIR", "XDG_CACHE_HOME"):
        monkeypatch.setenv(name, "")  # recorded, so that the test's own values are undone
        monkeypatch.delenv(name)
    for name, value in env.items():
        monkeypatch.setenv(name, str(tmp_path / value))
    monkeypatch.setattr(compiled, "_kernels", None)  # as before the first call in a process
    assert compiled.kernels() is not None
    assert os.environ["NUMBA_CACHE_DIR"] == str(tmp_path / expected)
