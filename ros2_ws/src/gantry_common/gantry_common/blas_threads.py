"""
One BLAS thread while a block runs, so that dense linear algebra gives the same bits anywhere.

OpenBLAS splits a Cholesky factorisation, a matrix-vector product and a triangular solve
differently for different thread counts, and the rounding follows the split: the same
call gives other bits under ``OPENBLAS_NUM_THREADS=1`` (a Dask worker) than on two cores
(a node). :func:`one_blas_thread` pins every OpenBLAS library loaded in the process
(numpy's and scipy's bundle one each) to one thread and restores the counts afterwards;
the libraries are found in ``/proc/self/maps`` and driven with :mod:`ctypes`, as
threadpoolctl does (not a dependency here). Where no OpenBLAS is found (another BLAS,
another OS) it does nothing: the bits are then only as stable as that BLAS.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import os
import threading
from typing import Iterator

THREAD_FUNCTIONS = (('scipy_openblas_set_num_threads64_', 'scipy_openblas_get_num_threads64_'),
                    ('scipy_openblas_set_num_threads', 'scipy_openblas_get_num_threads'),
                    ('openblas_set_num_threads64_', 'openblas_get_num_threads64_'),
                    ('openblas_set_num_threads', 'openblas_get_num_threads'))
"""(set, get) of the thread count, by the symbol prefixes the OpenBLAS builds use."""
_LOCK = threading.Lock()


def loaded_openblas_paths() -> tuple[str, ...]:
    """Return the files of the OpenBLAS libraries mapped into this process (Linux)."""
    try:
        with open('/proc/self/maps', encoding='utf-8') as maps:
            lines = maps.read().splitlines()
    except OSError:
        return ()
    paths = {line.split(maxsplit=5)[-1] for line in lines if len(line.split(maxsplit=5)) == 6}
    return tuple(sorted(p for p in paths if 'openblas' in os.path.basename(p).lower()))


@functools.lru_cache(maxsize=None)
def _thread_controls(paths: tuple[str, ...]) -> tuple[tuple[object, object], ...]:
    controls = []
    for path in paths:
        library = ctypes.CDLL(path)
        for set_name, get_name in THREAD_FUNCTIONS:
            if hasattr(library, set_name) and hasattr(library, get_name):
                setter, getter = getattr(library, set_name), getattr(library, get_name)
                setter.argtypes, setter.restype = [ctypes.c_int], None
                getter.argtypes, getter.restype = [], ctypes.c_int
                controls.append((setter, getter))
                break
    return tuple(controls)


def openblas_thread_controls() -> tuple[tuple[object, object], ...]:
    """Return (set, get) of the thread count of every loaded OpenBLAS (may be empty)."""
    return _thread_controls(loaded_openblas_paths())


@contextlib.contextmanager
def one_blas_thread() -> Iterator[int]:
    """Run the block with every loaded OpenBLAS on one thread; yield how many were pinned."""
    with _LOCK:  # two blocks in two threads would restore each other's counts
        controls = openblas_thread_controls()
        before = [getter() for _, getter in controls]
        for setter, _ in controls:
            setter(1)
        try:
            yield len(controls)
        finally:
            for (setter, _), count in zip(controls, before):
                setter(count)
