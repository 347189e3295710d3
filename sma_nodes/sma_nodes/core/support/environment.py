"""The numerical environment a result is computed in: library versions, BLAS kernels and CPU.

The same identification gives the same numbers bit for bit only in the same
process, or on the same machine with the same libraries: OpenBLAS (built
``DYNAMIC_ARCH``) picks its kernels per CPU, and another kernel set rounds
differently. Results made elsewhere are compared with the bounds of
``docs/reproducibility.md``, and the data the rig ships records where it was
made, so that a difference can be traced to its cause.
"""

import platform

import numpy as np
import scipy
import scipy.linalg  # noqa: F401  (loads scipy's own OpenBLAS, so that it is listed)
from threadpoolctl import threadpool_info

__all__ = ["numerics_environment"]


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
