"""Support for the numerical core: its errors, atomic file writes, the numerics environment
(BLAS kernels and thread limits) and the thinning of sample streams for a viewer.
"""

from .atomic import *  # noqa: F403
from .atomic import __all__ as _atomic
from .decimate import *  # noqa: F403
from .decimate import __all__ as _decimate
from .environment import *  # noqa: F403
from .environment import __all__ as _environment
from .errors import *  # noqa: F403
from .errors import __all__ as _errors

__all__ = [
    *_atomic,
    *_decimate,
    *_environment,
    *_errors,
]
