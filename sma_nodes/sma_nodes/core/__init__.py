"""Numerical core of the SMA damage-identification rig.

Plain functions and small dataclasses on numpy arrays. Nothing in this
package imports rclpy, so every piece can be tested against analytic truth
and used offline on recorded data. One subpackage per science, each a face
with ``__all__``; every import between them goes down this list:

- :mod:`.support`: errors, atomic files, the numerics environment;
- :mod:`.dynamics`: the structure, its sampled model, steppers and simulation;
- :mod:`.identification`: OKID, ERA, CBSI;
- :mod:`.control`: the SMA gain design;
- :mod:`.statistics`: the pooled t, detection, hit/miss POD;
- :mod:`.experiment`: configuration, trial set-up, the offline campaign, results;
- :mod:`.studies`: sweeps and POD studies.
"""

__all__ = [
    "support",
    "dynamics",
    "identification",
    "control",
    "statistics",
    "experiment",
    "studies",
]
