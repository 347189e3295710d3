"""The numerical environment a result is computed in: library versions, BLAS kernels and CPU.

The same identification gives the same numbers bit for bit only in the same
process, or on the same machine with the same libraries: OpenBLAS (built
``DYNAMIC_ARCH``) picks its kernels per CPU, and another kernel set rounds
differently. Results made elsewhere are compared with the bounds of
``docs/reproducibility.md``, and the data the rig ships records where it was
made, so that a difference can be traced to its cause.

It also holds the rig's thread limit: OpenBLAS starts one thread per core in
every process, and the rig's processes (campaign, sweep and POD workers, the
nodes) run side by side on few cores, where BLAS threads only contend
(2.8x the wall time of the quick start on 2 cores, issue 25). Every such
process calls :func:`limit_blas_threads` first, and the worker processes start
from :func:`worker_context`.
"""

import multiprocessing
import multiprocessing.context
import os
import platform

import numpy as np
import scipy
import scipy.linalg  # noqa: F401  (loads scipy's own OpenBLAS, so that it is listed)
from threadpoolctl import threadpool_info, threadpool_limits

__all__ = [
    "THREAD_VARIABLES",
    "blas_threads",
    "limit_blas_threads",
    "numerics_environment",
    "worker_context",
]

#: The caller's variables that choose the BLAS threads; with any set, the rig keeps that choice.
THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS")


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as cpuinfo:
            for line in cpuinfo:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _blas_libraries() -> str:
    libraries = []
    for pool in threadpool_info():
        if pool.get("user_api") != "blas":
            continue
        kernels = pool.get("architecture")
        name = f"{pool.get('internal_api', 'blas')} {pool.get('version') or '?'}"
        libraries.append(f"{name} ({kernels} kernels)" if kernels else name)
    return "; ".join(sorted(set(libraries))) or "unknown"


def numerics_environment() -> dict[str, str]:
    """Describe the environment this process computes in.

    Returns
    -------
    dict of str to str
        ``python``, ``numpy``, ``scipy`` (versions), ``blas`` (each BLAS
        library loaded, with its version and the kernel set it runs, e.g.
        ``openblas 0.3.31.188.0 (Haswell kernels)``), ``cpu`` (the CPU
        model) and ``machine`` (the architecture). Plain strings, so the
        mapping fits a bag's ``custom_data``.

    Examples
    --------
    >>> sorted(numerics_environment())
    ['blas', 'cpu', 'machine', 'numpy', 'python', 'scipy']
    """
    return {
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "blas": _blas_libraries(),
        "cpu": _cpu_model(),
        "machine": platform.machine(),
    }


def limit_blas_threads() -> str:
    """Run BLAS on one thread in this process, unless the caller chose otherwise.

    The caller chooses by setting one of :data:`THREAD_VARIABLES`, which
    OpenBLAS reads when it loads; then nothing is changed. Both BLAS
    libraries (numpy's and scipy's) are loaded by this module's imports, so
    the limit covers them. Safe to call more than once.

    Returns
    -------
    str
        What is in force, read back by :func:`blas_threads`, for a log line.
    """
    chosen = [f"{name}={os.environ[name]}" for name in THREAD_VARIABLES if os.environ.get(name)]
    if not chosen:
        threadpool_limits(1, user_api="blas")
    who = f"the caller's {', '.join(chosen)}" if chosen else "the rig's limit"
    return f"BLAS threads {blas_threads()} ({who})"


def blas_threads() -> list[int]:
    """The thread count of every BLAS library loaded in this process, as threadpoolctl reads it."""
    return sorted(pool["num_threads"] for pool in threadpool_info() if pool["user_api"] == "blas")


#: Imported once by the fork server, so that each worker it forks starts with them loaded.
WORKER_PRELOAD = ["sma_nodes.core.experiment.offline_campaign"]


def worker_context() -> multiprocessing.context.BaseContext:
    """How the rig starts its worker processes (campaign trials, sweep and POD campaigns): a fork server.

    A plain fork copies the parent's memory but not its threads: a parent that
    holds a ROS node (its DDS listener threads) gives children that hang for
    good when their garbage collector finalises the copied node. The fork
    server is a fresh single-threaded interpreter that has imported
    :data:`WORKER_PRELOAD`, so its forks are safe and still start at once.
    """
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(WORKER_PRELOAD)
    return context
