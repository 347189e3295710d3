"""System identification: OKID, robust ERA, CBSI (Eqs. 8-14 of Solbeck & Ray), their
settings, a trial assembled from keyed samples, and the data of an ERA stabilization diagram.
"""

from .assembly import *  # noqa: F403
from .assembly import __all__ as _assembly
from .cbsi import *  # noqa: F403
from .cbsi import __all__ as _cbsi
from .era import *  # noqa: F403
from .era import __all__ as _era
from .identify import *  # noqa: F403
from .identify import __all__ as _identify
from .okid import *  # noqa: F403
from .okid import __all__ as _okid
from .stabilization import *  # noqa: F403
from .stabilization import __all__ as _stabilization

__all__ = [
    *_assembly,
    *_cbsi,
    *_era,
    *_identify,
    *_okid,
    *_stabilization,
]
