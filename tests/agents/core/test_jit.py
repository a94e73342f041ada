"""The package imports and runs where numba has no writable cache (compiled in memory)."""

import subprocess
import sys

import pytest

SCRIPT = """
import warnings
import numba.core.caching as caching
caching.CacheImpl._locator_classes = []  # as where no cache directory is writable
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    import numpy as np
    from agents.estimation.kalman import small_matmul
    import agents
out = small_matmul(np.eye(2), np.full((2, 2), 3.0))
texts = [str(w.message) for w in caught if "numba cannot cache" in str(w.message)]
print(len(texts), float(out.sum()), "NUMBA_CACHE_DIR" in texts[0])
"""


def test_import_without_a_numba_cache_compiles_in_memory_and_warns_once():
    done = subprocess.run(
        [sys.executable, "-c", SCRIPT], capture_output=True, text=True, timeout=600
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["1", "12.0", "True"]


KERNEL = """
from agents.core.jit import njit


@njit
def double(x):
    return 2.0 * x
"""

CALL = """
import warnings
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    import kern
    out = kern.double(21.0)
print(out, sum("damaged numba cache" in str(w.message) for w in caught))
"""


@pytest.mark.slow
def test_a_truncated_cache_file_is_recompiled_and_overwritten(tmp_path):
    (tmp_path / "kern.py").write_text(KERNEL)

    def call():
        done = subprocess.run(
            [sys.executable, "-c", CALL],
            capture_output=True,
            text=True,
            timeout=600,
            cwd=tmp_path,
            env={**__import__("os").environ, "PYTHONPATH": str(tmp_path)},
        )
        assert done.returncode == 0, done.stderr
        return done.stdout.split()

    assert call() == ["42.0", "0"]  # compiled and cached
    for pattern in ("*.nbi", "*.nbc"):  # the index, then the data file, cut short
        for path in (tmp_path / "__pycache__").glob(pattern):
            path.write_bytes(path.read_bytes()[:20])
        assert call() == ["42.0", "1"]  # a miss, one warning
        assert call() == ["42.0", "0"]  # the file was rewritten


def test_the_first_compile_is_announced_once(monkeypatch, capsys):
    from agents.core import jit

    monkeypatch.setattr(jit, "UNCOMPILED", ["agents.x.kernel"])
    monkeypatch.setattr(jit, "_COMPILE_TOLD", [False])
    jit.tell_first_compile()
    jit.tell_first_compile()
    err = capsys.readouterr().err
    assert err.count("numba kernels are not compiled yet") == 1
    assert "python -m agents.warmup" in err
    monkeypatch.setattr(jit, "UNCOMPILED", [])
    monkeypatch.setattr(jit, "_COMPILE_TOLD", [False])
    jit.tell_first_compile()  # every kernel cached: silent
    assert capsys.readouterr().err == ""


READ_ONLY = """
mount --bind "$TREE" "$TREE" && mount -o remount,ro,bind "$TREE" &&
mount --bind "$HOME_RO" "$HOME_RO" && mount -o remount,ro,bind "$HOME_RO" &&
HOME="$HOME_RO" exec "$PYTHON" -c "$SCRIPT"
"""

READ_ONLY_SCRIPT = """
import warnings
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    import numpy as np
    from agents import HONU
rng = np.random.default_rng(0)
u = rng.normal(size=(200, 1))
y = 0.01 * np.cumsum(u)[:, None]
unit = HONU(2, 2, 2)
unit.fit(u, y)
run = unit.simulate(u, y[:2])
print(sum("numba cannot cache" in str(w.message) for w in caught), bool(np.isfinite(run).all()))
"""


def _can_mount_privately() -> bool:
    import os
    import shutil

    if os.geteuid() != 0 or shutil.which("unshare") is None:
        return False
    probe = subprocess.run(["unshare", "--mount", "true"], capture_output=True, timeout=60)
    return probe.returncode == 0


def test_a_read_only_install_and_home_import_and_run_compiled_in_memory(tmp_path):
    # as a user whose install and HOME are read-only: here the package tree and a HOME
    # bind-mounted read-only in a private mount namespace (root bypasses file modes, not
    # a read-only mount; the machine's Python lives under /root, 0700, so no other user
    # could start it)
    import os
    from pathlib import Path

    import pytest

    import agents

    if not _can_mount_privately():
        pytest.skip("needs root and unshare --mount for a read-only mount")
    home = tmp_path / "home"
    home.mkdir()
    env = {
        **os.environ,
        "TREE": str(Path(agents.__file__).parent),
        "HOME_RO": str(home),
        "PYTHON": sys.executable,
        "SCRIPT": READ_ONLY_SCRIPT,
    }
    env.pop("NUMBA_CACHE_DIR", None)
    done = subprocess.run(
        ["unshare", "--mount", "sh", "-c", READ_ONLY],
        capture_output=True,
        text=True,
        timeout=900,
        env=env,
        cwd=tmp_path,
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["1", "True"]
    assert "numba keeps them on disk" not in done.stderr  # the notice, if any, is true
