"""The experiment: the campaign configuration and how its keys are declared, each trial's
random streams and set-up, the offline campaign, the results document, and the ERA example of
a campaign's trial.
"""

from .config import *  # noqa: F403
from .config import __all__ as _config
from .era_example import *  # noqa: F403
from .era_example import __all__ as _era_example
from .keys import *  # noqa: F403
from .keys import __all__ as _keys
from .offline_campaign import *  # noqa: F403
from .offline_campaign import __all__ as _offline_campaign
from .results import *  # noqa: F403
from .results import __all__ as _results
from .trial_setup import *  # noqa: F403
from .trial_setup import __all__ as _trial_setup

__all__ = [
    *_config,
    *_era_example,
    *_keys,
    *_offline_campaign,
    *_results,
    *_trial_setup,
]
