"""Where numba keeps the compiled kernels: in the user's cache (`FDI_CACHE_DIR`/numba, ~/.cache/fdi/numba),
not beside the sources in the checkout, unless NUMBA_CACHE_DIR says otherwise."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[2]
CODE = "from fdi.robots import compiled; compiled.kernels(); from numba.core import config; print(config.CACHE_DIR)"


def numba_cache_dir(**env: str) -> str:
    base = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "FDI_CACHE_DIR", "XDG_CACHE_HOME")}
    out = subprocess.run([sys.executable, "-c", CODE], cwd=ROOT, capture_output=True, text=True, check=True,
                         env={**base, "PYTHONPATH": str(ROOT), **env})
    return out.stdout.strip()


@pytest.mark.parametrize("env, expected", [
    ({"FDI_CACHE_DIR": "{tmp}/fdi"}, "{tmp}/fdi/numba"),
    ({"XDG_CACHE_HOME": "{tmp}/xdg"}, "{tmp}/xdg/fdi/numba"),
    ({"FDI_CACHE_DIR": "{tmp}/fdi", "NUMBA_CACHE_DIR": "{tmp}/mine"}, "{tmp}/mine"),
])
def test_the_kernels_cache_is_in_the_user_cache_unless_numba_cache_dir_is_set(tmp_path, env, expected):
    env = {k: v.format(tmp=tmp_path) for k, v in env.items()}
    assert numba_cache_dir(**env) == expected.format(tmp=tmp_path)
