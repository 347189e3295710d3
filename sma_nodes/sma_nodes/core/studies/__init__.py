"""Studies over many campaigns: sweeps of detection power over a grid of settings, and POD
curves with a90/95 per loop.
"""

from .pod import *  # noqa: F403
from .pod import __all__ as _pod
from .sweep import *  # noqa: F403
from .sweep import __all__ as _sweep
from .sweep_findings import *  # noqa: F403
from .sweep_findings import __all__ as _sweep_findings

__all__ = [
    *_pod,
    *_sweep,
    *_sweep_findings,
]
