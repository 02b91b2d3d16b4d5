"""What every estimator returns: :class:`Estimate` (angles in rad, times in s) and the per-sample :data:`STATUSES`.

A module of its own so that the solvers, the readers and the viewers share
the result type without importing the dispatcher (:mod:`armik_pin.estimate`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: Per-sample status strings shared by every estimator.
STATUSES = (
    "ok",
    "height_clamped",
    "reach_clamped",
    "swivel_unobservable",
    "euler_singular",
    "missing",
    "gated",
    "height_slack",
)


@dataclass
class Estimate:
    """Joint angles estimated from a recording.

    Attributes:
        t: Sample times [s], shape (N,).
        q: Joint angles [rad], shape (N, 7), in the order of ``joint_names``
            (NaN only where ``status`` is ``"missing"`` and the method has no
            prediction).
        status: One status string per sample (see :data:`STATUSES`; a
            method may add its own, documented in its module).
        joint_names: The model's joint names.
        method: Name of the method that produced it.
        std: Standard deviation of each angle [rad], shape (N, 7), for
            methods that have one (filters), else ``None``.
        elbow_height: Measured elbow height above the shoulder along "up"
            [m], shape (N,), where the method computes it.
        timing: Wall-clock diagnostics [s] (e.g. ``{"total": ..., "per_sample": ...}``).
        extra: Method-specific per-sample arrays (documented by the method).
    """

    t: np.ndarray
    q: np.ndarray
    status: np.ndarray
    joint_names: tuple[str, ...]
    method: str
    std: np.ndarray | None = None
    elbow_height: np.ndarray | None = None
    timing: dict[str, float] = field(default_factory=dict)
    extra: dict[str, np.ndarray] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def status_counts(self) -> dict[str, int]:
        """How many samples have each status."""
        names, counts = np.unique(self.status, return_counts=True)
        return {str(k): int(c) for k, c in zip(names, counts)}
