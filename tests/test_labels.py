"""The message contract's labels and the sample key read from raw CDR."""

import pytest
from rclpy.serialization import serialize_message
from std_msgs.msg import Float64MultiArray

from sma_msgs_py import labels
from sma_msgs_py.convert import SampleKey, force_message, sensor_message


@pytest.mark.parametrize("build", [sensor_message, force_message])
def test_the_key_read_from_cdr_is_the_key_the_converter_wrote(build):
    values = [0.5, -1.0, 2.0, 0.25, 0.0, 1.5] if build is sensor_message else [1.0, 2.0, 3.0]
    data = serialize_message(build(SampleKey("rig/a", 797216915006, 1234), 42, values))
    assert labels.key_of_cdr(data) == (797216915006, 1234)


def test_a_message_without_a_sample_key_reads_as_none():
    assert labels.key_of_cdr(serialize_message(Float64MultiArray())) is None
    assert labels.key_of_cdr(b"\x00\x01") is None
    assert labels.trial_of(Float64MultiArray()) is None


def test_labels_read_back_what_they_write():
    assert labels.truth_trial(labels.truth_label(17)) == 17
    assert labels.truth_trial(labels.gain_label("position")) is None
    assert labels.gain_mode(labels.gain_label("full_state")) == "full_state"
    assert labels.identified_trial(labels.identified_label(9, "full_state/healthy")) == (
        9,
        "full_state/healthy",
    )
    assert labels.identified_trial(labels.truth_label(9)) is None
    with pytest.raises(ValueError):
        labels.truth_trial("emulator_truth/trial/x")
