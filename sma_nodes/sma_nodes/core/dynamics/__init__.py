"""Structural dynamics: the spring-mass chain, its sampled state-space model, the plant and
controller steppers of a digital loop, and the per-sample and block simulations of a trial.
"""

from .block import *  # noqa: F403
from .block import __all__ as _block
from .controller import *  # noqa: F403
from .controller import __all__ as _controller
from .layout import *  # noqa: F403
from .layout import __all__ as _layout
from .plant import *  # noqa: F403
from .plant import __all__ as _plant
from .simulate import *  # noqa: F403
from .simulate import __all__ as _simulate
from .statespace import *  # noqa: F403
from .statespace import __all__ as _statespace
from .steppers import *  # noqa: F403
from .steppers import __all__ as _steppers
from .structure import *  # noqa: F403
from .structure import __all__ as _structure

__all__ = [
    *_block,
    *_controller,
    *_layout,
    *_plant,
    *_simulate,
    *_statespace,
    *_steppers,
    *_structure,
]
