"""One BLAS thread for small problems: on shared cores, threads cost more than they gain.

Two BLAS threads on a problem of a few hundred numbers wait on each other (an RLS update
of 286 weights: 36 us alone, 75 us with one busy neighbour core; 42 us on one thread).
:class:`one_blas_thread` sets every loaded BLAS library to one thread for a block and
restores it after. It keeps threadpoolctl's library handles (found once), so entering
and leaving costs a few microseconds (a get and two sets per library, about 1 us each)
where ``threadpoolctl.threadpool_limits`` costs 120 us and ``ThreadpoolController.limit``
14 us: cheap enough for every RLS update.
"""

from __future__ import annotations

from typing import Any

_LIBRARIES: dict[str, list] = {}

# below this many Jacobian entries (samples x parameters) a batch fit runs on one thread
SMALL_PROBLEM = 2_000_000


def _blas_libraries(which: str = "all") -> list:
    """The loaded BLAS libraries' threadpoolctl handles (found once).

    ``which="scipy"``: only scipy's (``scipy.linalg.blas``, what RLS calls), so an online
    update sets one library, not two (each get or set is a call of about 1 us).
    """
    if which not in _LIBRARIES:
        from threadpoolctl import ThreadpoolController

        found = ThreadpoolController().select(user_api="blas").lib_controllers
        if which == "scipy":
            found = [lib for lib in found if "scipy.libs" in str(lib.filepath)] or found
        _LIBRARIES[which] = found
    return _LIBRARIES[which]


class one_blas_thread:  # noqa: N801 - used like a function: ``with one_blas_thread():``
    """Context manager: the BLAS libraries on one thread inside, as they were after.

    Parameters
    ----------
    active : bool
        False: do nothing (a large problem keeps its threads).
    which : {"all", "scipy"}
        Every loaded BLAS library, or scipy's only (see :func:`_blas_libraries`).
    """

    __slots__ = ("active", "which", "saved")

    def __init__(self, active: bool = True, which: str = "all") -> None:
        self.active, self.which = active, which
        self.saved: list[int] = []

    def __enter__(self) -> one_blas_thread:
        if self.active:
            libraries = _blas_libraries(self.which)
            self.saved = [lib.get_num_threads() for lib in libraries]
            for lib, n in zip(libraries, self.saved, strict=True):
                if n != 1:
                    lib.set_num_threads(1)
        return self

    def __exit__(self, *exc: Any) -> None:
        if self.active:
            for lib, n in zip(_blas_libraries(self.which), self.saved, strict=True):
                if n != 1:
                    lib.set_num_threads(n)
