"""The package imports and runs where numba has no writable cache (compiled in memory)."""

import subprocess
import sys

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
