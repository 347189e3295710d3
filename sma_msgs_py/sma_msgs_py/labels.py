"""The text the rig writes into standard messages: matrix layout labels and the sample key.

``std_msgs/Float64MultiArray`` matrices carry a label and the names of the
stacked matrices in their first layout dimension, ``<label>:<names>`` (see
:func:`sma_msgs_py.convert.matrices_message`; the label alone is refused):

- ``emulator_truth/trial/<trial id>:M,D,K``: the plant's true M, D, K of a trial
  (optional: a rig without a ground truth publishes none);
- ``gain/<mode>:F``: a gain F, active at the controller or designed by the identifier;
- ``identified/trial/<trial id>/<population label>:M,D,K``: an identified M, D, K.

The functions below give and read the label part (before the ``:``).

A trial announcement names its random-stream population (one of :data:`POPULATIONS`) and the
population label the identifier files it under: :data:`DESIGN_LABEL`, or ``<case>/healthy``
and ``<case>/damaged`` (:data:`CASE_LABEL`).

Sample messages carry the key ``<rig>/<trial>/<index>`` in ``header.frame_id``
(:class:`sma_msgs_py.convert.SampleKey`). :func:`key_of_cdr` reads it from a
serialized message without decoding the rest, for a recorder that takes its
messages raw.
"""

from typing import Any, Literal

__all__ = [
    "POPULATIONS",
    "DESIGN_LABEL",
    "CASE_LABEL",
    "truth_label",
    "truth_trial",
    "gain_label",
    "gain_mode",
    "identified_label",
    "identified_trial",
    "key_of_cdr",
    "trial_of",
]

#: Random-stream keys of a trial: ``design`` is the healthy open-loop population the gains are
#: designed from.
POPULATIONS = ("design", "healthy", "damaged")
#: The population label of the design trials, which the identifier's ``design_gain`` designs from.
DESIGN_LABEL = "design"
#: The population label of a case's healthy or damaged trials (``open_loop/healthy``, ...).
CASE_LABEL = "<case>/<healthy|damaged>"

_TRUTH = "emulator_truth/trial/"
_GAIN = "gain/"
_IDENTIFIED = "identified/trial/"


def truth_label(trial: int) -> str:
    """Label of the emulator's truth of ``trial``."""
    return f"{_TRUTH}{trial}"


def truth_trial(label: str) -> int | None:
    """The trial id of a truth label; None for another label.

    Raises
    ------
    ValueError
        For a truth label whose trial id is not an integer.
    """
    return int(label.rsplit("/", 1)[1]) if label.startswith(_TRUTH) else None


def gain_label(mode: str) -> str:
    """Label of a gain for feedback ``mode``."""
    return f"{_GAIN}{mode}"


def gain_mode(label: str) -> str:
    """The feedback mode of a gain label."""
    return label.split("/", 1)[-1]


def identified_label(trial: int, population: str) -> str:
    """Label of the identified matrices of ``trial``, filed under ``population``."""
    return f"{_IDENTIFIED}{trial}/{population}"


def identified_trial(label: str) -> tuple[int, str] | None:
    """``(trial id, population label)`` of an identified label; None for another label."""
    if not label.startswith(_IDENTIFIED):
        return None
    trial, _, population = label[len(_IDENTIFIED) :].partition("/")
    return int(trial), population


def key_of_cdr(data: bytes) -> tuple[int, int] | None:
    """``(trial, index)`` of the sample key in a serialized (CDR) stamped message's frame_id, or None.

    A ``std_msgs/Header`` leads the message: encapsulation (4 bytes), stamp
    (8), then frame_id as a length-prefixed string; read without decoding the rest.
    """
    try:
        order: Literal["little", "big"] = "little" if data[1] == 1 else "big"
        length = int.from_bytes(data[12:16], order)
        _, trial, index = bytes(data[16 : 16 + length - 1]).decode("ascii").rsplit("/", 2)
        return int(trial), int(index)
    except (IndexError, ValueError, UnicodeDecodeError):
        return None


def trial_of(msg: Any) -> int | None:
    """The trial id in a sample message's (or its CDR bytes') key, or None (not a sample, or a malformed key)."""
    if isinstance(msg, bytes):
        key = key_of_cdr(msg)
        return None if key is None else key[0]
    if not hasattr(msg, "header"):
        return None
    try:
        return int(msg.header.frame_id.rsplit("/", 2)[1])
    except (ValueError, IndexError):
        return None
