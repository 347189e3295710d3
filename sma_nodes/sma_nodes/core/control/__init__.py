"""Structural matrix assignment: the output-feedback gain ``F`` of ``u = u_c - F y`` designed
for the sampled-data loop, and the effective structure of the closed loop; for today's layout
and for any layout's assignable block; mass assignment through the
feedthrough-compensated accelerometer loop.
"""

from .design import *  # noqa: F403
from .design import __all__ as _design
from .layout_design import *  # noqa: F403
from .layout_design import __all__ as _layout_design
from .layout_loops import *  # noqa: F403
from .layout_loops import __all__ as _layout_loops
from .mass_assignment import *  # noqa: F403
from .mass_assignment import __all__ as _mass_assignment

__all__ = [
    *_design,
    *_layout_design,
    *_layout_loops,
    *_mass_assignment,
]
