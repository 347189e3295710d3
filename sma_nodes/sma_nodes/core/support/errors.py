"""Exception hierarchy of the numerical core.

Every error a user can provoke with bad input derives from :class:`SmaError`,
so callers (the CLI, the nodes) can report it without a traceback.
"""

import sys
from collections.abc import Iterator
from contextlib import contextmanager

__all__ = [
    "SmaError",
    "StructureError",
    "DataError",
    "IdentificationError",
    "DesignError",
    "ConfigError",
    "report_user_error",
    "prefixed",
]


class SmaError(Exception):
    """Base class of every error raised on purpose by the core."""


class StructureError(SmaError, ValueError):
    """A structure that is not physical (non-positive mass or stiffness...)."""


class DataError(SmaError, ValueError):
    """Input or output samples of the wrong shape or with non-finite values."""


class IdentificationError(SmaError):
    """The data cannot give a model (too few samples, singular model...)."""


class DesignError(SmaError):
    """A feedback gain that cannot be designed or would destabilise the loop."""


class ConfigError(SmaError, ValueError):
    """A campaign configuration with an unknown key, a wrong type or value."""


def report_user_error(prog: str, error: SmaError) -> int:
    """Tell a user mistake in one line on stderr, ``<prog>: error: <what>``; its exit code, 2."""
    print(f"{prog}: error: {error}", file=sys.stderr)
    return 2


@contextmanager
def prefixed(
    where: str,
    catch: type[Exception] | tuple[type[Exception], ...] = SmaError,
    raise_as: type[Exception] | None = None,
) -> Iterator[None]:
    """Re-raise a ``catch`` error (a type, or a tuple of them) of the body as one line that
    starts with ``where``.

    It is raised as ``raise_as`` (default: the error's own type), without the chained
    traceback: the message says where and what, as every user error does.
    """
    try:
        yield
    except catch as exc:
        raise (raise_as or type(exc))(f"{where}{exc}") from None
