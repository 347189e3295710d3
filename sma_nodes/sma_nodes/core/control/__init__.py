"""Structural matrix assignment: the output-feedback gain ``F`` of ``u = u_c - F y`` designed
for the sampled-data loop, and the effective structure of the closed loop.
"""

from .design import *  # noqa: F403
from .design import __all__ as _design

__all__ = [
    *_design,
]
