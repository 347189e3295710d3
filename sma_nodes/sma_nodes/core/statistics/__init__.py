"""Statistics of damage detection: the pooled t statistic (Eqs. 19-20), how a result is read
(detected, increased, unchanged; the spring signature), and MIL-HDBK-1823A hit/miss POD.
"""

from .detection import *  # noqa: F403
from .detection import __all__ as _detection
from .hitmiss import *  # noqa: F403
from .hitmiss import __all__ as _hitmiss
from .pooled_t import *  # noqa: F403
from .pooled_t import __all__ as _pooled_t

__all__ = [
    *_detection,
    *_hitmiss,
    *_pooled_t,
]
