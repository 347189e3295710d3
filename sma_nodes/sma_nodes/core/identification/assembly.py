"""Assembling a trial from samples that may arrive in any order, twice, or not at all."""

import numpy as np
from numpy.typing import ArrayLike

from ..support.errors import DataError

__all__ = ["SampleOrderError", "TrialAssembler"]


class SampleOrderError(DataError):
    """A sample whose stamp is out of order with its neighbours' (index k stamped before k - 1, or after k + 1)."""


class TrialAssembler:
    """Collects the measured and excitation samples of one trial by sample index.

    Parameters
    ----------
    samples : int
        Samples in the trial.
    widths : dict of str to int
        Stream name to sample width, e.g. ``{"measured": 6, "excitation": 3}``.
    """

    def __init__(self, samples: int, widths: dict):
        self.samples = samples
        self._data = {name: np.full((samples, width), np.nan) for name, width in widths.items()}
        self._seen = {name: np.zeros(samples, dtype=bool) for name in widths}
        self._stamps = {name: np.zeros(samples, dtype=np.int64) for name in widths}
        self._stamped = {name: np.zeros(samples, dtype=bool) for name in widths}
        self._highest = {name: -1 for name in widths}  # highest stamped index
        self.duplicates = 0

    def add(self, stream: str, index: int, values: ArrayLike, stamp_ns: int | None = None) -> bool:
        """Store one sample; False for a duplicate (the first copy is kept).

        With ``stamp_ns``, stamps must rise with the index: a sample stamped
        not after the nearest stamped sample before it, or not before the
        nearest one after it, is refused (and so leaves a gap).

        Raises
        ------
        SampleOrderError
            For a stamp out of order with a stored neighbour's.
        DataError
            For an unknown stream, an index outside the trial or a wrong width.
        """
        if stream not in self._data:
            raise DataError(f"unknown stream {stream!r}")
        if not 0 <= index < self.samples:
            raise DataError(f"sample index {index} is outside the trial's 0..{self.samples - 1}")
        row = np.asarray(values, dtype=float)
        if row.shape != self._data[stream].shape[1:]:
            raise DataError(
                f"{stream} sample has shape {row.shape}, expected {self._data[stream].shape[1:]}"
            )
        seen, stamps = self._seen[stream], self._stamps[stream]
        if seen[index]:
            self.duplicates += 1
            return False
        if stamp_ns is not None:
            lower, higher = self._neighbours(stream, index)
            if lower is not None and stamp_ns <= stamps[lower]:
                raise SampleOrderError(
                    f"{stream} sample {index} is stamped {stamp_ns} ns, not after sample {lower} ({stamps[lower]} ns)"
                )
            if higher is not None and stamp_ns >= stamps[higher]:
                raise SampleOrderError(
                    f"{stream} sample {index} is stamped {stamp_ns} ns, not before sample {higher} "
                    f"({stamps[higher]} ns)"
                )
            stamps[index] = stamp_ns
            self._stamped[stream][index] = True
            self._highest[stream] = max(self._highest[stream], index)
        self._data[stream][index] = row
        seen[index] = True
        return True

    def _neighbours(self, stream, index):
        """The nearest stamped indices below and above ``index`` (None if none).

        O(1) for samples arriving in order; a search only for late ones.
        """
        stamped = self._stamped[stream]
        if index > 0 and stamped[index - 1]:
            lower = index - 1
        else:
            below = np.flatnonzero(stamped[:index])
            lower = int(below[-1]) if below.size else None
        if index > self._highest[stream]:
            return lower, None
        return lower, index + 1 + int(np.argmax(stamped[index + 1 :]))

    def missing(self) -> dict:
        """Number of samples still missing per stream."""
        return {name: int(self.samples - seen.sum()) for name, seen in self._seen.items()}

    @property
    def complete(self) -> bool:
        return all(seen.all() for seen in self._seen.values())

    def array(self, stream: str) -> np.ndarray:
        """The stream's samples in index order (NaN where missing)."""
        return self._data[stream]
