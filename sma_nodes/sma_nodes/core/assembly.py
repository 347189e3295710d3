"""Assembling a trial from samples that may arrive in any order, twice, or not at all."""

import numpy as np

from .errors import DataError

__all__ = ["TrialAssembler"]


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
        self.duplicates = 0

    def add(self, stream: str, index: int, values) -> bool:
        """Store one sample; False for a duplicate (the first copy is kept).

        Raises
        ------
        DataError
            For an unknown stream, an index outside the trial or a wrong width.
        """
        if stream not in self._data:
            raise DataError(f"unknown stream {stream!r}")
        if not 0 <= index < self.samples:
            raise DataError(f"sample index {index} is outside the trial's 0..{self.samples - 1}")
        row = np.asarray(values, dtype=float)
        if row.shape != self._data[stream].shape[1:]:
            raise DataError(f"{stream} sample has shape {row.shape}, expected {self._data[stream].shape[1:]}")
        if self._seen[stream][index]:
            self.duplicates += 1
            return False
        self._data[stream][index] = row
        self._seen[stream][index] = True
        return True

    def missing(self) -> dict:
        """Number of samples still missing per stream."""
        return {name: int(self.samples - seen.sum()) for name, seen in self._seen.items()}

    @property
    def complete(self) -> bool:
        return all(seen.all() for seen in self._seen.values())

    def array(self, stream: str) -> np.ndarray:
        """The stream's samples in index order (NaN where missing)."""
        return self._data[stream]
