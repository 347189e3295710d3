"""Trial assembly from samples that arrive in any order, twice, out of order or not at all."""

import numpy as np
import pytest

from sma_nodes.core.identification.assembly import SampleOrderError, TrialAssembler
from sma_nodes.core.support.errors import DataError

PERIOD = 200_000_000


def _assembler(samples=5):
    return TrialAssembler(samples, {"measured": 2, "excitation": 1})


def test_samples_in_any_arrival_order_give_the_index_ordered_arrays():
    assembler = _assembler()
    for index in (3, 0, 4, 1, 2):
        assert assembler.add("measured", index, [index, -index], index * PERIOD)
        assert assembler.add("excitation", index, [10 * index], index * PERIOD)
    assert assembler.complete and assembler.missing() == {"measured": 0, "excitation": 0}
    np.testing.assert_array_equal(assembler.array("measured"), [[k, -k] for k in range(5)])
    np.testing.assert_array_equal(assembler.array("excitation")[:, 0], 10 * np.arange(5))


def test_a_duplicate_is_refused_and_counted_and_the_first_copy_kept():
    assembler = _assembler()
    assert assembler.add("measured", 2, [1.0, 1.0], 2 * PERIOD)
    assert not assembler.add("measured", 2, [9.0, 9.0], 2 * PERIOD)
    assert assembler.duplicates == 1
    np.testing.assert_array_equal(assembler.array("measured")[2], [1.0, 1.0])


@pytest.mark.parametrize(
    "neighbour, stamp", [(1, 1 * PERIOD), (1, 0), (3, 3 * PERIOD), (3, 4 * PERIOD)]
)
def test_a_stamp_out_of_order_with_a_neighbour_is_refused_and_leaves_a_gap(neighbour, stamp):
    assembler = _assembler()
    assembler.add("measured", neighbour, [0.0, 0.0], neighbour * PERIOD)
    with pytest.raises(SampleOrderError, match=f"sample 2 is stamped {stamp} ns"):
        assembler.add("measured", 2, [0.0, 0.0], stamp)
    assert assembler.missing()["measured"] == 4


def test_missing_samples_are_counted_per_stream_and_stay_nan():
    assembler = _assembler()
    for index in (0, 1, 3):
        assembler.add("measured", index, [1.0, 1.0])
    assert assembler.missing() == {"measured": 2, "excitation": 5} and not assembler.complete
    assert np.isnan(assembler.array("measured")[[2, 4]]).all()


@pytest.mark.parametrize(
    "stream, index, values, message",
    [
        ("velocity", 0, [0.0], "unknown stream 'velocity'"),
        ("measured", 5, [0.0, 0.0], r"index 5 is outside the trial's 0..4"),
        ("measured", -1, [0.0, 0.0], r"index -1 is outside"),
        ("measured", 0, [0.0], r"shape \(1,\), expected \(2,\)"),
    ],
)
def test_bad_samples_raise_a_data_error_naming_the_problem(stream, index, values, message):
    with pytest.raises(DataError, match=message):
        _assembler().add(stream, index, values)


def test_stamps_are_checked_against_the_nearest_stored_neighbours_not_only_the_adjacent_ones():
    assembler = _assembler(10)
    for index in (0, 1, 2, 8):
        assembler.add("measured", index, [0.0, 0.0], index * PERIOD)
    # a forged sample 4 stamped before sample 2, while 3 is still on its way
    with pytest.raises(SampleOrderError, match="not after sample 2"):
        assembler.add("measured", 4, [9.0, 9.0], 2 * PERIOD - 1)
    with pytest.raises(SampleOrderError, match="not before sample 8"):
        assembler.add("measured", 5, [9.0, 9.0], 8 * PERIOD)
    for index in (3, 4, 5, 6, 7, 9):
        assert assembler.add("measured", index, [0.0, 0.0], index * PERIOD)
    assert assembler.missing()["measured"] == 0
