"""One-line user errors re-raised with where they happened."""

import pytest

from sma_nodes.core.support.errors import ConfigError, DesignError, SmaError, prefixed


def test_an_error_keeps_its_type_and_gains_the_prefix():
    with pytest.raises(DesignError) as caught:
        with prefixed("case full_state: "):
            raise DesignError("the loop is unstable")
    assert str(caught.value) == "case full_state: the loop is unstable"
    assert caught.value.__cause__ is None and caught.value.__suppress_context__


def test_a_caught_error_is_raised_as_the_type_asked_for():
    with pytest.raises(ConfigError, match=r"^pod\.fractions: must be > 0$"):
        with prefixed("pod.fractions: ", ValueError, ConfigError):
            raise ValueError("must be > 0")


def test_a_tuple_of_types_is_caught():
    for error in (OSError("unreachable"), ValueError("not an address")):
        with pytest.raises(SmaError, match=f"^scheduler x: {error}$"):
            with prefixed("scheduler x: ", (OSError, ValueError), SmaError):
                raise error


def test_other_errors_pass_unchanged():
    with pytest.raises(KeyError):
        with prefixed("where: ", ValueError):
            raise KeyError("x")
    with pytest.raises(TypeError, match="^plain$"):
        with prefixed("where: "):  # SmaError by default
            raise TypeError("plain")
    with prefixed("where: "):
        value = 1
    assert value == 1 and issubclass(ConfigError, SmaError)
