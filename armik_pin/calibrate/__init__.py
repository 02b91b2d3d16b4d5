"""Set-up calibration: the device base, the grasp, the shoulder centre, the
segment lengths and the sensors' placement from one session.

Nonlinear least squares over the whole session (CasADi for the residuals
and their exact Jacobians, compiled once and mapped over the samples; a
Levenberg-Marquardt with geodesic acceleration whose steps eliminate the
block-banded trajectory part by a banded Cholesky factorisation and solve
the parameters' Schur complement). Unknowns: the joint trajectory ``q_k``
(7 per sample, started from the default estimator ``robust``) and the free
set-up parameters θ. Residuals of every sample ``k``:

* hand pose: ``FK_hand(q_k; θ)`` against ``B(θ) · M_k · G(θ)`` with ``M_k``
  the device's tool pose (its FK of the encoders, device root frame) or the
  recorded hand pose; position over ``σ_p`` and rotation (log map) over
  ``σ_r`` of the pose noise model;
* accelerometers, all six axes: the specific force predicted at each
  sensor, ``R_sᵀ (a_s − g)`` with ``a_s`` the central second difference of
  the sensor's position over ``q_{k−1}, q_k, q_{k+1}`` (uneven steps
  allowed), against the readings, over the sensor noise's standard deviation
  (white noise and per-run bias together).

Parameters (groups of ``free``):

* ``base`` (6): device base correction, translation [m] and rotation vector
  [rad] about the shoulder centre, both in the arm's base frame;
* ``grasp`` (6): grasp correction in the tool frame: the wrist centre's
  translation [m] and a rotation about the wrist centre [rad];
* ``shoulder`` (3): shoulder centre translation in the base frame [m]
  (moves the first arm joint);
* ``lengths`` (2): upper-arm length (moves the elbow joint along the upper
  arm) and forearm length (moves the wrist joints along the pronation axis) [m];
* ``sensors`` (4): each accelerometer's shift along the upper arm [m] and
  rotation about it [rad].

Directions no session can identify (:data:`STRUCTURAL`) are kept at their
nominal values and reported with the reason and what would fix them: a turn
of the device base about the vertical through the shoulder centre (gravity
is unchanged by a rotation about the vertical, so the readings are the same
and the hand poses are reached by the shoulder turned as much), the grasp's
rotation about the wrist centre (the spherical wrist absorbs it; the
accelerometers are on the upper arm) and the shoulder centre moved together
with the device base (the whole scene translates). The fit's steps are
confined to the complement of those directions, so the normal equations
stay regular. The sensor errors carry the accelerometer noise model's prior
(per-run bias, misalignment and scale standard deviations), which damps the
directions a session excites little.

After convergence the marginal covariance of θ (Schur complement of the
trajectory block, scaled by the residual variance, plus the prior) gives
each parameter's standard deviation and the correlations; eigen-directions
of the scaled information matrix of the data with almost no information are
reported as not identifiable, with the motion that would identify them, and
raise :class:`CalibrationError` naming the parameters.

Lengths in metres, angles in radians (printed in mm and degrees).

Modules:

- :mod:`.parameters`: the parameters (names, groups, units, named parts of θ), the free set and the
  structural constraints;
- :mod:`.residuals`: the CasADi residual functions of one sample and their input/output layouts;
- :mod:`.fit`: :func:`calibrate`, the Levenberg-Marquardt fit and the covariance;
- :mod:`.result`: :class:`CalibrationResult`;
- :mod:`.edits`: the calibrated set-up (URDF and sensor edits, the setup file written) and the base-error
  helpers.
"""

from __future__ import annotations

from ..exceptions import CalibrationError
from .edits import base_error_split, corrected_placements, edited_arm, heading, perturbed_device, write_calibrated_setup
from .fit import calibrate
from .parameters import (
    CONVERGED_DECREASE,
    CORRELATION_THRESHOLD,
    GEODESIC_ACCELERATION,
    GROUPS,
    IDENTIFIABILITY_RATIO,
    MOTION_HINTS,
    N_THETA,
    PARAMETERS,
    STRUCTURAL,
    default_free,
    structural_constraints,
)
from .result import CalibrationResult

__all__ = [
    "CONVERGED_DECREASE",
    "CORRELATION_THRESHOLD",
    "GEODESIC_ACCELERATION",
    "GROUPS",
    "IDENTIFIABILITY_RATIO",
    "MOTION_HINTS",
    "N_THETA",
    "PARAMETERS",
    "STRUCTURAL",
    "CalibrationError",
    "CalibrationResult",
    "base_error_split",
    "calibrate",
    "corrected_placements",
    "default_free",
    "edited_arm",
    "heading",
    "perturbed_device",
    "structural_constraints",
    "write_calibrated_setup",
]
