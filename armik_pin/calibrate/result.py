"""The result of a calibration: corrections, their uncertainty, the calibrated models."""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field

import numpy as np

from ..io.recording import Recording
from ..model.arm import ArmModel
from ..model.noise import remove_bias_scale
from .parameters import CORRELATION_THRESHOLD


@dataclass
class CalibrationResult:
    """What :func:`calibrate` found.

    Attributes:
        names: Free parameter names.
        units: ``"m"`` or ``"rad"`` per parameter.
        correction: Estimated correction of each parameter (from the
            given set-up) [m or rad].
        std: Its standard deviation [m or rad].
        correlation: Correlation matrix of the corrections.
        unidentifiable: ``(parameter names, motion hint)`` of each direction
            the session cannot identify.
        structural: ``(parameter names, reason, what fixes it)`` of each
            direction no session identifies (:data:`STRUCTURAL`), kept at
            its nominal value; a parameter that lies wholly in one has a
            zero correction and an infinite ``std``.
        arm: The calibrated arm model.
        device: The calibrated device (``None`` without one).
        q: The joint trajectory of the fit [rad], shape (N, 7).
        iterations: Levenberg-Marquardt iterations.
        converged: Whether the step and gradient tests were met.
        cost: Final cost (half the sum of squared normalised residuals).
        rms: RMS of the normalised residuals, by block (``pose``, ``acc``).
        timing: Wall-clock [s] (``build``, ``solve``, ``covariance``, ``total``).
        changes: Set-up values after calibration, by key (for the writer).
        cost_history: The cost at the start and after each accepted step.
        information: Eigenvalues of the data's information matrix of the
            corrections scaled to 1 mm / 0.1 deg (ascending; in the
            complement of the :attr:`structural` directions), and
        directions: its eigenvectors (columns) as scaled corrections of ``names``.
    """

    names: list[str]
    units: list[str]
    correction: np.ndarray
    std: np.ndarray
    correlation: np.ndarray
    unidentifiable: list[tuple[list[str], str]]
    structural: list[tuple[list[str], str, str]]
    arm: ArmModel
    device: object
    q: np.ndarray
    iterations: int
    converged: bool
    cost: float
    rms: dict[str, float]
    timing: dict[str, float] = field(default_factory=dict)
    changes: dict = field(default_factory=dict)
    cost_history: list[float] = field(default_factory=list)
    information: np.ndarray | None = None
    directions: np.ndarray | None = None

    def corrected_readings(self, recording: Recording) -> Recording:
        """A copy of ``recording`` with the estimated accelerometer bias and scale removed
        (what :meth:`~armik_pin.model.setup.Setup.read_recording` of the written set-up does);
        misalignment is in the calibrated sensor frames of :attr:`arm`."""
        out = copy.copy(recording)
        errors = self.changes.get("accelerometer_errors")
        if errors is not None:
            out.acc_a = remove_bias_scale(recording.acc_a, *errors[0])
            out.acc_b = remove_bias_scale(recording.acc_b, *errors[1])
        return out

    def correlations(self, threshold: float = CORRELATION_THRESHOLD) -> list[tuple[str, str, float]]:
        """Pairs of parameters whose correlation exceeds ``threshold`` in magnitude."""
        out = []
        n = len(self.names)
        for i in range(n):
            for j in range(i + 1, n):
                c = float(self.correlation[i, j])
                if abs(c) > threshold:
                    out.append((self.names[i], self.names[j], c))
        return out

    def report(self) -> list[str]:
        """The parameters with their standard deviation, correlations and non-identifiable directions."""
        lines = [f"{'parameter':<18}{'correction':>14}{'std':>12}  unit"]
        shown = {"m": (1e3, "mm"), "rad": (180.0 / math.pi, "deg"), "m/s2": (1.0, "m/s2"), "1": (100.0, "%")}
        for name, unit, c, s in zip(self.names, self.units, self.correction, self.std):
            k, u = shown[unit]
            sd = f"{s * k:>12.4f}" if math.isfinite(s) else f"{'nominal':>12}"
            lines.append(f"{name:<18}{c * k:>14.4f}{sd}  {u}")
        corr = self.correlations()
        for names, reason, fix in self.structural:
            lines.append(f"kept at nominal (no session identifies it): {names}: {reason}; fixed by {fix}")
        lines.append("correlations above 0.9: " + (", ".join(f"{a}~{b} {c:+.3f}" for a, b, c in corr) if corr else "none"))
        if self.unidentifiable:
            for names, hint in self.unidentifiable:
                lines.append(f"not identifiable: {names}; would need: {hint}")
        else:
            lines.append("not identifiable: none")
        lines.append(
            f"{self.iterations} iterations, {'converged' if self.converged else 'NOT converged'}, residual RMS "
            f"pose {self.rms['pose']:.3f}, accelerometers {self.rms['acc']:.3f} (in noise standard deviations), "
            f"{self.timing.get('total', float('nan')):.1f} s"
        )
        return lines
