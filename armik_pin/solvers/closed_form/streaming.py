"""The streaming closed-form estimator :class:`AnalyticEstimator`: one sample at a time, with state.

Each :meth:`~AnalyticEstimator.step` runs the compiled step of
:mod:`armik_pin.solvers.closed_form.hinted` when a C compiler is available:
the sample's inputs go straight into the kernel's input vector, the kernel
reads the estimator's state vector (:mod:`~armik_pin.solvers.closed_form.state`)
and writes the next one, and the sample's intermediates (:attr:`AnalyticEstimator.last`)
are built only when read. Without a compiler, and for the samples the kernel
leaves to Python (a held swivel, a singular group), :func:`solve_step` solves
the sample from the same state with the Python kernels
(:func:`~armik_pin.solvers.closed_form.sample.solve_from_state`: the candidate
continuing the previous elbows; the discrete choices referred to the previous
estimates extrapolated, :func:`~armik_pin.solvers.closed_form.branch.reference_history`),
reading and writing the same state vector with the same rules.
Base frame, metres, radians.
"""

from __future__ import annotations

import math
import struct

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from ...exceptions import InputError
from ...inputs import acc_floats, check_initial, hand_pose_floats, plausible_sample
from .bend import SINGULAR_TOLERANCE, solve_best_bend
from .branch import reference_extrapolation, reference_history
from .euler import rodrigues
from .flags import FLAG_HEIGHT, FLAG_REACH, STATUS_OF_FLAGS, solution_flags
from .height import height_coefficients
from .compiled import StepKernel, continuing_library
from .hinted import INPUT
from .sample import ClosedFormOptions, Sample, reference_elbow, solve_from_state
from .state import LAYOUT, NS, advanced, missed, pack, unpack
from ..backends import SCALAR
from .swivel import SWIVEL_TOLERANCE, geometry

__all__ = ["AnalyticEstimator", "solve_step"]

_SE3 = pin.SE3
_POSE = struct.Struct("12d").pack_into  # rotation rows and position into the homogeneous layout
_HINT = struct.Struct("8d").pack_into  # the hinted flag and the hint
_HINTED = INPUT["hinted"][0]
_HAS_E = LAYOUT["has_e"][0]
_ND, _F64, _S3 = np.ndarray, np.dtype(np.float64), (3,)


def solve_step(G, opts, ca, cb, first, first_elbow, s_old, s_new, p, rot, fa, fb, ref=None, held_side=None,
               ref_elbow=None) -> Sample | None:  # fmt: skip
    """One streaming step with the Python kernels, from state vector ``s_old`` to ``s_new`` (may be the same array).

    Args:
        G, opts, ca, cb: The arm's constants, the tolerances and the height coefficients.
        first, first_elbow: The estimator's first-sample hint [rad] (7) and its
            elbow minus the shoulder centre [m] (the direction a first held swivel takes).
        s_old, s_new: State vectors (:mod:`~armik_pin.solvers.closed_form.state`).
        p, rot, fa, fb: The sample (plain floats: position [m], rotation row-major, specific forces [m/s²]).
        ref: A hint [rad] (7 floats) for this sample only (see :meth:`AnalyticEstimator.step`).
        held_side: With ``ref``: a callable giving the direction a held swivel takes.
        ref_elbow: With ``ref``: the hint's elbow point [m].

    Returns:
        The :class:`~armik_pin.solvers.closed_form.sample.Sample`, or ``None``
        for an implausible (missing) sample (only the sample index moves on).
    """
    v = s_old.tolist()
    if not plausible_sample(p, rot, fa, fb, G.s):
        s_new[:] = missed(v)
        return None
    if ref is None:
        a, b, c, order = reference_history(SCALAR, v, first)
        out = solve_from_state(G, opts, ca, cb, p, rot, fa, fb, v, reference_extrapolation(SCALAR, a, b, c, order),
                               first_elbow, hold=a)  # fmt: skip
    else:
        out = solve_from_state(G, opts, ca, cb, p, rot, fa, fb, None, ref, held_side, ref_elbow)
    out.acc = (fa, fb)
    s_new[:] = advanced(SCALAR, v, out.q, out.elbow, out.m, out.branch < 0)
    return out


class AnalyticEstimator:
    """Streaming closed-form estimator: one sample at a time, with state.

    Args:
        arm: The arm model.
        initial: Optional configuration hint [rad], shape (7,): chooses the
            elbow branch and the free choices of the first sample (and after
            :meth:`reset`).
        swivel_tolerance: Half vertical range of the swivel circle [m] below
            which the swivel is held (status ``swivel_unobservable``).
        singular_tolerance: Sine of the angle between the first and third
            axes of a three-axis group below which it is singular.
        jit: Run each step (continuing or hinted, ``step(..., hint=...)``,
            the filters' hot path) as machine code
            (:mod:`armik_pin.solvers.closed_form.hinted`: the same kernels
            compiled once per arm, about 1 s at the first step or at
            :meth:`compile_hinted`; the state stays in the kernel's buffers
            from step to step; a held swivel or a singular group runs
            the Python kernels): ``None`` when a C compiler is on the
            ``PATH`` (else the Python kernels, the same numbers to rounding,
            1e-12 rad), ``True`` required, ``False`` never.

    Attributes:
        elbow: Elbow point of the last valid sample in the base frame [m] (3-tuple).
        candidates: The two elbow candidates of the last valid sample [m].
        branch: Index of the chosen candidate (-1: swivel held).
        swivel: Swivel angle of the last valid sample [rad] (0: elbow lowest on the circle).
        height: Last measured elbow height above the shoulder [m].
        last: The intermediates of the last sample (its swivel circle
            ``last.circ``, chosen elbow ``last.elbow`` [m], swivel angle
            ``last.swivel`` [rad], ...; ``None`` after a missing sample), as
            the filters use them.

    Raises:
        SensorGeometryError: The accelerometers are at the same distance from the shoulder.
    """

    def __init__(
        self,
        arm,
        initial: npt.ArrayLike | None = None,
        swivel_tolerance: float = SWIVEL_TOLERANCE,
        singular_tolerance: float = SINGULAR_TOLERANCE,
        jit: bool | None = None,
    ) -> None:
        self.arm = arm
        self._g = geometry(arm)
        self._jit = jit
        self._kernel = None  # the compiled hinted solve (None: not built yet; False: none, see compile_hinted)
        self._opts = ClosedFormOptions(swivel_tolerance, singular_tolerance)
        self._ca, self._cb = height_coefficients(arm)
        init = check_initial(arm, initial)
        self._initial = None if init is None else tuple(float(x) for x in init)
        self._hint = self._initial if self._initial is not None else self._g.centre
        self._hint_elbow = reference_elbow(arm, np.array(self._hint))
        self._nan = (math.nan,) * 7
        # Elbow minus shoulder centre at q = 0 (base frame) [m]: the elbow of a
        # hint is Rot(b1, q1) Rot(b2, q2) Rot(b3, q3) of it (the three shoulder
        # axes pass through the shoulder centre).
        self._elbow0 = reference_elbow(arm, np.zeros(7))
        # Forearm (wrist minus elbow) at q = 0 with the elbow bent to the middle of
        # its range (base frame) [m]: with it a hint's elbow side is defined even
        # when the hint's arm is straight (see _hint_side).
        bent = np.zeros(7)
        bent[3] = self._g.centre[3]
        fb = arm.wrist_position(bent) - arm.elbow_position(bent)
        self._forearm_bent = (float(fb[0]), float(fb[1]), float(fb[2]))
        self._state = np.zeros(NS)  # the Python kernels' state (the compiled kernel keeps its own)
        self.reset()

    @property
    def geometry(self):
        """The arm's closed-form constants (:class:`~armik_pin.solvers.closed_form.swivel.Geometry`)."""
        return self._g

    def reset(self) -> None:
        """Forget the previous samples (the next one uses ``initial`` or the limits)."""
        self._state[:] = 0.0
        if self._kernel:
            self._kernel.state[:] = 0.0
        self.last = None
        self._valid = None  # the last sample that was not missing

    def _current_state(self) -> np.ndarray:
        return self._kernel.state if self._kernel else self._state

    @property
    def elbow(self):
        """Elbow point of the last valid sample in the base frame [m] (3-tuple; ``None`` before one)."""
        return None if self._valid is None else self._valid.elbow

    @property
    def candidates(self):
        """The two elbow candidates of the last valid sample [m] (``None`` before one)."""
        return None if self._valid is None else self._valid.cands

    @property
    def branch(self) -> int:
        """Index of the chosen candidate of the last valid sample (-1: swivel held, or none yet)."""
        return -1 if self._valid is None else self._valid.branch

    @property
    def swivel(self) -> float:
        """Swivel angle of the last valid sample [rad] (0: elbow lowest on the circle; NaN before one)."""
        return math.nan if self._valid is None else self._valid.swivel

    @property
    def height(self) -> float:
        """Last measured elbow height above the shoulder [m] (NaN before one)."""
        return math.nan if self._valid is None else self._valid.height

    def hint_elbow(self, hint) -> tuple[float, float, float]:
        """Elbow point of configuration ``hint`` [rad] in the base frame [m] (plain floats).

        ``s + Rot(b1, q1) Rot(b2, q2) Rot(b3, q3) (e0 - s)`` with ``b_i`` the
        shoulder axes and ``e0`` the elbow at ``q = 0`` (equal to
        :meth:`armik_pin.model.arm.ArmModel.elbow_position` to rounding).
        """
        b = self._g.b
        cos, sin = math.cos, math.sin
        q1, q2, q3 = hint[0], hint[1], hint[2]
        v = rodrigues(b[2], self._elbow0, cos(q3), sin(q3))
        v = rodrigues(b[1], v, cos(q2), sin(q2))
        vx, vy, vz = rodrigues(b[0], v, cos(q1), sin(q1))
        s = self._g.s
        return (s[0] + vx, s[1] + vy, s[2] + vz)

    def _hint_side(self, hint) -> tuple[float, float, float]:
        """Direction from the shoulder-wrist line to the elbow of ``hint`` with its elbow bent to mid-range.

        The held swivel of a hinted sample (``swivel_unobservable``, or a
        straight arm, where the hint's own elbow lies on the shoulder-wrist
        line) is carried over from this direction: it is the hint's elbow
        side in its bending plane, defined for any hint (the upper arm's
        rotation about its own axis), unlike the hint's elbow point.
        """
        b = self._g.b
        q1, q2, q3 = hint[0], hint[1], hint[2]
        c1, s1, c2, s2, c3, s3 = math.cos(q1), math.sin(q1), math.cos(q2), math.sin(q2), math.cos(q3), math.sin(q3)
        u = rodrigues(b[0], rodrigues(b[1], rodrigues(b[2], self._elbow0, c3, s3), c2, s2), c1, s1)
        f = rodrigues(b[0], rodrigues(b[1], rodrigues(b[2], self._forearm_bent, c3, s3), c2, s2), c1, s1)
        wx, wy, wz = u[0] + f[0], u[1] + f[1], u[2] + f[2]
        k = (u[0] * wx + u[1] * wy + u[2] * wz) / (wx * wx + wy * wy + wz * wz)
        return (u[0] - k * wx, u[1] - k * wy, u[2] - k * wz)

    def step(self, hand_pose, acc_a: npt.ArrayLike, acc_b: npt.ArrayLike, hint=None) -> tuple[np.ndarray, str]:
        """Estimate one sample.

        Args:
            hand_pose: Hand pose in the base frame: a ``pinocchio.SE3`` or
                ``(position (3,) [m], quaternion (4,) x, y, z, w)``.
            acc_a: Specific force of accelerometer A in its frame [m/s²], (3,).
            acc_b: Specific force of accelerometer B in its frame [m/s²], (3,).
            hint: Optional configuration hint [rad] (7,) for this sample
                only, e.g. a filter's prediction: the sample is solved as a
                first sample with ``initial=hint`` would be, without
                constructing an estimator — the elbow candidate whose full
                solution has the smaller limit violation, then is nearest
                the hint (sum of squared angle differences), is taken
                instead of the one continuing the previous samples; a held
                swivel is carried over from the hint's elbow side (its
                upper arm's rotation about its axis, defined also for a
                straight hint), and the free
                choices (elbow bend and Euler branches on a limit tie, the
                free angle at a singularity, the 2π representative of a
                joint range wider than a turn) refer to the hint. The state
                is updated as without a hint, so later samples continue
                from this one.

        Returns:
            (q [rad] shape (7,), status). A non-finite or implausible input
            (:func:`plausible_sample`) gives NaN angles
            and ``"missing"`` and leaves the state unchanged.

        Samples are taken as equally spaced in time: every call, a missing
        sample too, is one step of the elbow prediction that picks the branch.
        """
        q, status = self.step_floats(hand_pose, acc_a, acc_b, hint)
        return np.array(q), status

    def step_floats(self, hand_pose, acc_a, acc_b, hint=None, hold=None) -> tuple[tuple[float, ...], str]:
        """:meth:`step` with the angles as a tuple of 7 floats [rad] (the filters' hot path).

        ``hold`` (7 floats [rad], with ``hint``): a held swivel is carried over
        from this configuration's elbow side instead of the hint's.
        """
        kern = self._kernel
        if kern is None:
            self.compile_hinted()
            kern = self._kernel
        if not kern:
            return self._python_step(hand_pose, acc_a, acc_b, hint, hold)
        x = kern.inputs
        if isinstance(hand_pose, _SE3):
            kern.pose[...] = hand_pose.homogeneous
        else:
            p, r = hand_pose_floats(hand_pose)
            _POSE(x, 0, r[0], r[1], r[2], p[0], r[3], r[4], r[5], p[1], r[6], r[7], r[8], p[2])
        if type(acc_a) is _ND and acc_a.dtype is _F64 and acc_a.shape == _S3:
            kern.fa[...] = acc_a
        else:
            kern.fa[...] = acc_floats(acc_a, "acc_a")
        if type(acc_b) is _ND and acc_b.dtype is _F64 and acc_b.shape == _S3:
            kern.fb[...] = acc_b
        else:
            kern.fb[...] = acc_floats(acc_b, "acc_b")
        if hint is None:
            x[_HINTED] = 0.0
        else:
            ref = self._hint_tuple(hint)
            if ref is None:
                self._bad_hint(hint, *self._floats(x), kern.state)
                return self._nan, "missing"
            _HINT(x, 8 * _HINTED, 1.0, *ref)
        o = kern.run(hint is None and kern.state[_HAS_E] > 0.5)
        if o[10]:  # missing
            self.last = None
            return self._nan, "missing"
        if o[9]:  # left to the Python kernels: solved from the state before the step
            out = self._solve(kern.previous, kern.state, *self._floats(x), hint, hold)
        else:
            out = kern.sample(o, STATUS_OF_FLAGS[int(o[11])])
        self.last = self._valid = out
        return out.q, out.status

    @staticmethod
    def _floats(x: np.ndarray):
        """The sample in the kernel's input vector as plain floats: (position, rotation row-major, fa, fb)."""
        v = x[0:22].tolist()
        return (v[3], v[7], v[11]), (*v[0:3], *v[4:7], *v[8:11]), v[16:19], v[19:22]

    @staticmethod
    def _hint_tuple(hint) -> tuple | None:
        """``hint`` as 7 floats [rad], ``None`` when it is not 7 finite numbers."""
        try:
            ref = tuple(map(float, hint))
        except (TypeError, ValueError):
            return None
        return ref if len(ref) == 7 and math.isfinite(sum(ref)) else None

    def _bad_hint(self, hint, p, rot, fa, fb, state) -> None:
        """A bad hint: the sample counts (as every call does); a missing sample returns, else raise.

        Raises:
            InputError: The sample is not missing.
        """
        state[0] += 1.0  # the sample index moves on (see state.LAYOUT)
        self.last = None
        if plausible_sample(p, rot, fa, fb, self._g.s):
            raise InputError(f"hint must be 7 finite joint angles [rad], got {hint!r}")

    def _solve(self, s_old, s_new, p, rot, fa, fb, hint, hold) -> Sample | None:
        """:func:`solve_step` with this estimator's constants (``hint``: 7 floats or ``None``)."""
        if hint is None:
            return solve_step(self._g, self._opts, self._ca, self._cb, self._hint, self._hint_elbow, s_old, s_new,
                              p, rot, fa, fb)  # fmt: skip
        ref = tuple(map(float, hint))
        held = ref if hold is None else hold
        return solve_step(self._g, self._opts, self._ca, self._cb, self._hint, self._hint_elbow, s_old, s_new,
                          p, rot, fa, fb, ref, lambda: self._hint_side(held), self.hint_elbow(ref))  # fmt: skip

    def _python_step(self, hand_pose, acc_a, acc_b, hint, hold) -> tuple[tuple[float, ...], str]:
        """:meth:`step_floats` with the Python kernels only (no compiled step)."""
        p, rot = hand_pose_floats(hand_pose)
        fa = acc_floats(acc_a, "acc_a")
        fb = acc_floats(acc_b, "acc_b")
        s = self._state
        if hint is not None and self._hint_tuple(hint) is None:
            self._bad_hint(hint, p, rot, fa, fb, s)
            return self._nan, "missing"
        out = self._solve(s, s, p, rot, fa, fb, hint, hold)
        self.last = out
        if out is None:
            return self._nan, "missing"
        self._valid = out
        return out.q, out.status

    def mirror_last(self, hand_pose, hint) -> tuple[tuple[float, ...], str]:
        """Solve the last sample again with its other elbow candidate, and continue from it.

        For a filter whose branch test (:mod:`armik_pin.solvers.filters.mirror`)
        found that the readings favour the mirror candidate: the same
        circle, the other candidate, the seven angles chosen as in
        :meth:`step` with ``hint`` (limit violation, then distance to the
        hint); the state (:attr:`last`, the elbow history) then continues
        from the mirror.

        Args:
            hand_pose: The last sample's hand pose (as given to :meth:`step`).
            hint: Configuration hint [rad] (7 floats) for the free choices.

        Returns:
            ``(q, status)``: the angles [rad] (tuple of 7 floats) and status.

        Raises:
            InputError: The last sample has no chosen candidate (missing, or its swivel held).
        """
        last = self.last
        if last is None or last.branch < 0:
            raise InputError("the last sample has no elbow candidate to mirror (missing, or its swivel was held)")
        _, rot = hand_pose_floats(hand_pose)
        other = 1 - last.branch
        circ = last.circ
        cx, cy, cz = circ["c"]
        rho = circ["rho"]
        e = last.cands[other]
        m = ((e[0] - cx) / rho, (e[1] - cy) / rho, (e[2] - cz) / rho)
        ref = tuple(float(x) for x in hint)
        sol = solve_best_bend(self._g, circ["n"], m, circ["c4"], circ["s4"], rot, ref, self._opts.singular_tolerance)
        flags = last.flags & (FLAG_REACH | FLAG_HEIGHT)
        flags |= solution_flags(sol)
        out = Sample()
        out.q = tuple(sol.q)
        out.flags = flags
        out.status = STATUS_OF_FLAGS[flags]
        out.m = m
        out.elbow = e
        out.cands = last.cands
        out.branch = other
        out.swivel = -last.swivel
        out.height = last.height
        out.wrist = last.wrist
        out.circ = circ
        out.acc = last.acc
        s = self._current_state()
        k, hist, _, _, q_hist = unpack(s)
        if hist:
            hist[-1] = (hist[-1][0], e)
        if q_hist:
            q_hist[-1] = (q_hist[-1][0], out.q)
        pack(s, k, hist, e, m, q_hist)
        self.last = self._valid = out
        return out.q, out.status

    def compile_hinted(self, loop: bool = False) -> bool:
        """Build the compiled step (continuing and hinted samples) now rather than at the first step.

        Compiling takes about 1 s once per arm and process (later estimators
        of the arm reuse it); a control loop calls this before its first
        sample (:class:`~armik_pin.solvers.filters.kalman.KalmanEstimator` and
        :class:`~armik_pin.solvers.filters.ekf.EKFEstimator` do it when constructed).

        Args:
            loop: Also build the lean kernel of continuing samples (the batch's
                compiled loop, :mod:`~armik_pin.solvers.closed_form.compiled`:
                about 1 s more, once per arm's constants and process; a
                continuing step then costs about 15 % less). Without it the
                lean kernel runs when the arm's loop is built already.

        Returns:
            Whether the steps run as machine code (``False``: ``jit=False``,
            or no C compiler with ``jit=None``).

        Raises:
            SolverError: ``jit=True`` and the compilation failed.
        """
        if self._kernel is None:
            if self._jit is False:
                self._kernel = False
            else:
                kern = StepKernel(self._g, self._jit)
                if kern.compiled:
                    x = kern.inputs
                    for name, value in (("ca", self._ca), ("cb", self._cb), ("first", self._hint),
                                        ("sing_tol", (self._opts.singular_tolerance,)),
                                        ("swivel_tol", (self._opts.swivel_tolerance,)), ("valid", (1.0,))):  # fmt: skip
                        start, n = INPUT[name]
                        x[start : start + n] = value
                    kern.state[:] = self._state
                    self._kernel = kern
                else:
                    self._kernel = False
        if loop and self._kernel and not self._kernel.loop:
            library = continuing_library(self._g, self._jit)
            if library is not None:
                self._kernel.use_loop(library)
        return self._kernel is not False
