"""Seven independent linear Kalman filters on joint angles: the algebra written once, compiled.

Each joint's state is its angle and ``order - 1`` derivatives (order 3: angle
[rad], velocity [rad/s], acceleration [rad/s²]; order 2: angle and velocity)
driven by white noise in the last one (:func:`~armik_pin.solvers.filters.motion.white_jerk_matrices`).
The measurement is the angle (or, for a held swivel, the pseudo-measurement
"the velocity is zero"). The algebra of one step is written once, generic in
the order, against a backend (:func:`_predict_joint`, :func:`_update_joint`,
:func:`_adapt_joint`, and the limit projection :func:`armik_pin.angles.project_state`); :func:`kernels` builds CasADi
functions of the seven joints from it, compiled to machine code where a C
compiler exists (:mod:`armik_pin.solvers.jit`) and run by CasADi's virtual
machine otherwise, and :class:`JointKalmanFilter` calls them through zero-copy
buffers. Batch and streaming run the same two functions (predict, update).

State layout (one flat vector, :class:`Layout`): the means (7 × order), the
upper triangles of the covariances (7 × order (order + 1) / 2, row-major),
then per joint the process-noise scale, the running mean of the normalised
innovations, their running mean square (-1: none yet) and the overshoot
beyond the limits.
"""

from __future__ import annotations

import math
import casadi as ca
import numpy as np
import numpy.typing as npt

from ...angles import project_state, wrap
from ...exceptions import InputError, SolverError
from ..backends import CASADI
from ..jit import compile_function, have_compiler
from .motion import INITIAL_ACCELERATION_STD, INITIAL_VELOCITY_STD, MOVEMENT_DURATION, white_jerk_matrices
from .noise_model import MAX_VARIANCE

#: Time constant [s] of the process-noise adaptation of the joint filters
#: (:func:`_adapt_joint`): the shortest phase of a human arm
#: movement (a tenth of a second: the acceleration phase of a fast reach or
#: of a push), so the filter's bandwidth follows each phase of the motion.
ADAPT_TIME = 0.1

#: Largest normalised innovation [std] one sample adds to the process-noise
#: adaptation of :func:`_adapt_joint` (a 3σ innovation; beyond it an
#: outlier or a switch of the elbow branch would count as much as a lag).
INNOVATION_CLIP = 3.0


def triangle(order: int) -> dict[tuple[int, int], int]:
    """Index of entry ``(i, j)`` (either order) of a symmetric ``order × order`` matrix in its row-major upper triangle."""
    idx, k = {}, 0
    for i in range(order):
        for j in range(i, order):
            idx[i, j] = idx[j, i] = k
            k += 1
    return idx


# ---------------------------------------------------------------- the algebra (one copy)
def _predict_joint(m, p, c, qs, sc, tri):
    """Prediction of one joint: ``m ← F m``, ``P ← F P Fᵀ + sc Q``.

    ``m`` (order,), ``p`` upper triangle, ``c`` the transition's coefficients
    ``t^k / k!`` (``c[0]`` unused: 1), ``qs`` the process covariance's upper
    triangle at the prior's density, ``sc`` its scale. ``F`` is the upper
    triangular Toeplitz matrix of ``c``.
    """
    n = len(m)
    mp = []
    for i in range(n):
        acc = None
        for k in range(1, n - i):
            term = c[k] * m[i + k]
            acc = term if acc is None else acc + term
        mp.append(m[i] if acc is None else m[i] + acc)
    # A = F P (full), then P' = A Fᵀ + sc Q (upper triangle)
    a = [[None] * n for _ in range(n)]
    for i in range(n):
        for j in range(n):
            acc = p[tri[i, j]]
            for k in range(1, n - i):
                acc = acc + c[k] * p[tri[i + k, j]]
            a[i][j] = acc
    pp = [None] * len(p)
    for i in range(n):
        for j in range(i, n):
            acc = a[i][j]
            for l in range(j + 1, n):
                acc = acc + c[l - j] * a[i][l]
            pp[tri[i, j]] = acc + sc * qs[tri[i, j]]
    return mp, pp


def _update_joint(m, p, comp, y, si, tri):
    """Kalman update of one joint by a measurement of state component ``comp`` with innovation
    ``y`` and inverse innovation variance ``si``: ``k = P e_c si``, ``m ← m + k y``, ``P ← P - k (P e_c)ᵀ``."""
    n = len(m)
    k = [p[tri[i, comp]] * si for i in range(n)]
    mu = [m[i] + k[i] * y for i in range(n)]
    pu = [None] * len(p)
    for i in range(n):
        for j in range(i, n):
            pu[tri[i, j]] = p[tri[i, j]] - k[i] * p[tri[comp, j]]
    return mu, pu


def _adapt_joint(xp, y, si, sc, nu_mean, v, top, g):
    """Process-noise scale of one joint adapted to its innovation ``y`` [rad] (model variance ``1/si``).

    The innovations of the optimal filter are white (uncorrelated in
    time). A filter whose process noise is too small for the motion lags
    the measurements, and its innovations keep one sign for as long as
    the lag lasts; one whose process noise is too large follows their
    noise, and consecutive innovations alternate. So with ``ν_k = y_k /
    √v`` (the innovation over its own running RMS, ``v`` an exponential
    average of ``y²`` over ``adapt_time``: a measurement variance that is
    wrong by a constant factor, e.g. a preset that counts per-run sensor
    errors as white noise, does not matter), clipped to
    ±:data:`INNOVATION_CLIP`, and ``ν̄`` the running mean of the ``ν``
    before it (same weight ``β = dt / adapt_time``), the statistic ``c =
    ν_k ν̄ √((2 - β)/β)`` has zero mean and unit variance for white
    innovations and is positive while the filter lags. The scale's log
    moves by ``c dt / adapt_time`` when ``c > 0`` and by ``c dt /
    release_time`` when ``c < 0`` (a stochastic approximation of the
    whiteness condition): it rises within a phase of the motion and
    relaxes to the prior over one prior movement
    (:data:`~armik_pin.solvers.filters.motion.MOVEMENT_DURATION`). The asymmetry follows the two errors'
    costs: too little process noise costs a lag that grows with the
    motion's speed, too much costs at most the measurement noise, the
    closed form's own error. The scale stays within ``[1, a_max]``:
    never below the prior (the paper's filter is the smoothest it
    gets), never past the scale at which one step's process noise alone
    reaches :data:`~armik_pin.solvers.filters.motion.MAX_VARIANCE`.

    Args:
        xp: Backend.
        y, si: The innovation and its inverse variance.
        sc, nu_mean, v: The joint's scale, running mean of ``ν`` and running mean
            square of ``y`` (negative: none yet, the model's ``1/si`` is used).
        top: The largest scale.
        g: The step's constants ``(eta, eta_release, beta, mean_gain)``.

    Returns:
        ``(scale, nu_mean, v)`` after this sample.
    """
    eta, eta_release, beta, gain = g
    v = xp.where(v < 0.0, 1.0 / si, v)
    nu = xp.where(v > 0.0, y / xp.sqrt(v), 0.0)
    nu = xp.where(nu > INNOVATION_CLIP, INNOVATION_CLIP, xp.where(nu < -INNOVATION_CLIP, -INNOVATION_CLIP, nu))
    c = nu * nu_mean * gain
    a = sc * xp.exp(c * xp.where(c > 0.0, eta, eta_release))
    scale = xp.where(a < 1.0, 1.0, xp.where(a < top, a, top))
    return scale, nu_mean + beta * (nu - nu_mean), v + beta * (y * y - v)


# ---------------------------------------------------------------- layout and kernels
class Layout:
    """Named slices of the flat state vector of :class:`JointKalmanFilter` for one order.

    Attributes:
        order: States per joint; ``tri``: entries of one covariance's upper triangle.
        mean, cov: The means (7 × order) and the covariances' upper triangles (7 × tri).
        scale, nu, v, over: Per joint (7 each) the process-noise scale, the running mean of
            the normalised innovations, their running mean square (-1: none yet) and the
            overshoot beyond the limits [rad].
        size: Length of the vector.
    """

    def __init__(self, order: int) -> None:
        self.order = order
        self.tri = order * (order + 1) // 2
        self.mean = slice(0, 7 * order)
        self.cov = slice(7 * order, 7 * (order + self.tri))
        start = self.cov.stop
        self.scale, self.nu, self.v, self.over = (slice(start + 7 * k, start + 7 * k + 7) for k in range(4))
        self.size = start + 28


#: The kernel's parameters of a time step (groups of 7 after two scalars): ``c1 = t``,
#: ``c2 = t²/2`` (the transition), the largest process-noise scale per joint, then the
#: process covariances' upper triangles at the prior's density (7 × tri).
_P_TOP = slice(2, 9)
_P_Q = 9
#: The kernel's measurement inputs, groups of 7: the angle measurements [rad], their
#: variances [rad²] (inf: no update), the rate pseudo-measurements' variances [(rad/s)²]
#: (inf: none), lower and upper limits [rad], bounded (1/0), the ranges' centres [rad];
#: then predict (1/0), adapt (1/0), and the adaptation's eta, eta_release, beta, mean_gain.
_M_Z, _M_R, _M_RR, _M_LO, _M_HI, _M_BOUNDED, _M_CENTRE = (slice(7 * k, 7 * k + 7) for k in range(7))
_M_PREDICT, _M_ADAPT = 49, 50
_M_CONSTANTS = slice(51, 55)
_M_SIZE = 55


def _split(state, layout: Layout):
    n, t = layout.order, layout.tri
    mean, cov = state[layout.mean], state[layout.cov]
    return [mean[n * j : n * j + n] for j in range(7)], [cov[t * j : t * j + t] for j in range(7)]


def _join(ms, ps, extra) -> list:
    out = [x for m in ms for x in m] + [x for p in ps for x in p]
    for e in extra:
        out += list(e)
    return out


def joint_step(xp, state, params, meas, layout: Layout) -> tuple[list, list, list, list]:
    """One step of the seven joint filters (the one copy of the algebra).

    The prediction over the step (none where ``predict`` is 0), then per
    joint: the angle update (innovation wrapped to (-π, π]; a no-op for an
    infinite variance) and, with ``adapt``, the process-noise adaptation
    (:func:`_adapt_joint`); the projection onto the limits; the rate
    pseudo-measurement (a no-op for an infinite variance); the projection again.

    Args:
        xp: Backend (:data:`CASADI`).
        state: The flat state (:class:`Layout`), a sequence of scalars.
        params: The time step's constants (:data:`_P_TOP`).
        meas: The measurements and flags (:data:`_M_Z`).

    Returns:
        ``(predicted, predicted angles, updated, updated angles)``: the flat
        states and their angles [rad] wrapped about the ranges' centres (7 each).
    """
    tri, t = triangle(layout.order), layout.tri
    ms, ps = _split(state, layout)
    z, r, rr, lo, hi, bounded, centre = (meas[s] for s in (_M_Z, _M_R, _M_RR, _M_LO, _M_HI, _M_BOUNDED, _M_CENTRE))
    flag, adapt, g = meas[_M_PREDICT], meas[_M_ADAPT], tuple(meas[_M_CONSTANTS])
    c = (1.0, flag * params[0], flag * params[1])
    top = params[_P_TOP]
    scale, nus, vs, overs = (list(state[s]) for s in (layout.scale, layout.nu, layout.v, layout.over))
    pred_m, pred_p, pred_w, out_m, out_p, out_w = [], [], [], [], [], []
    for j in range(7):
        qs = [flag * q for q in params[_P_Q + t * j : _P_Q + t * j + t]]
        m, p = _predict_joint(ms[j], ps[j], c, qs, scale[j], tri)
        pred_m.append(m)
        pred_p.append(p)
        pred_w.append(wrap(m[0], centre[j], xp))
        y = wrap(z[j] - m[0], 0.0, xp)
        si = 1.0 / (p[0] + r[j])
        new = _adapt_joint(xp, y, si, scale[j], nus[j], vs[j], top[j], g)
        scale[j], nus[j], vs[j] = (xp.where(adapt, a, b) for a, b in zip(new, (scale[j], nus[j], vs[j])))
        m, p = _update_joint(m, p, 0, y, si, tri)
        m, over, _ = project_state(xp, m, overs[j], centre[j], lo[j], hi[j], bounded[j])
        m, p = _update_joint(m, p, 1, -m[1], 1.0 / (p[tri[1, 1]] + rr[j]), tri)
        m, overs[j], w = project_state(xp, m, over, centre[j], lo[j], hi[j], bounded[j])
        out_m.append(m)
        out_p.append(p)
        out_w.append(w)
    extra = [state[layout.scale], state[layout.nu], state[layout.v], state[layout.over]]
    return _join(pred_m, pred_p, extra), pred_w, _join(out_m, out_p, [scale, nus, vs, overs]), out_w


_KERNELS: dict[tuple[int, bool | None], tuple[ca.Function, bool]] = {}


def kernel(order: int, jit: bool | None = None) -> tuple[ca.Function, bool]:
    """The CasADi function of :func:`joint_step` for ``order``, built and compiled once per
    process (``jit``: see :func:`armik_pin.solvers.jit.compile_function`; not compiled,
    CasADi's virtual machine runs it).

    Returns:
        ``(function, compiled)``: ``function(state, params, meas) -> (predicted,
        predicted angles, updated, updated angles)``.
    """
    key = (order, have_compiler() if jit is None else bool(jit))
    if key not in _KERNELS:
        lay = Layout(order)
        s = ca.SX.sym("state", lay.size)
        pp = ca.SX.sym("params", _P_Q + 7 * lay.tri)
        mm = ca.SX.sym("meas", _M_SIZE)
        sv, pv, mv = ([x[i] for i in range(x.shape[0])] for x in (s, pp, mm))
        out = [ca.vertcat(*o) for o in joint_step(CASADI, sv, pv, mv, lay)]
        fun = ca.Function(f"joint_kf_{order}", [s, pp, mm], out)
        _KERNELS[key] = compile_function(fun, jit, "the joint Kalman filter")
    return _KERNELS[key]


class JointKalmanFilter:
    """Seven independent linear Kalman filters on joint angles (the kernel of this module).

    Joint limits (``lower``/``upper``, optional): after each update an angle
    outside its joint's range is projected back onto it (:func:`~armik_pin.angles.project_state`).
    Joints whose range spans a full turn are not projected. :attr:`overshoot`
    says how far beyond its limits each angle was before a projection.

    Args:
        variance: Measurement variance per joint [rad²], shape (7,).
        psd: Process noise density per joint (see
            :func:`~armik_pin.solvers.filters.motion.motion_psd`), shape (7,).
        order: 3 (white jerk) or 2 (constant velocity).
        center: Centre of each joint's output range [rad], shape (7,).
        initial_velocity_std: Prior std of the initial velocity [rad/s].
        initial_acceleration_std: Prior std of the initial acceleration [rad/s²].
        lower: Lower joint limits [rad] (7,) to project onto (``None``: none).
        upper: Upper joint limits [rad] (7,).
        adapt_time: Time constant [s] of the process-noise adaptation
            (:func:`_adapt_joint`); ``None`` (default): the density ``psd`` throughout.
        release_time: Time constant [s] over which the adapted scale relaxes
            back to the prior (default :data:`~armik_pin.solvers.filters.motion.MOVEMENT_DURATION`).
        jit: Compile the kernel (see :func:`armik_pin.solvers.jit.compile_function`).

    Attributes:
        mean: State mean (7, order): angle [rad], velocity [rad/s] (and
            acceleration [rad/s²]); ``None`` before the first measurement.
        cov: State covariance per joint (7, order, order).
        overshoot: Per joint, the largest distance [rad] beyond its limit at
            which an update (or :meth:`initialise`) left the angle before the
            projection brought it back, since the last :meth:`reset`, (7,)
            (0: the projection changed nothing).
        scale: Process-noise scale per joint (7,) (1 without ``adapt_time``).
        compiled: Whether the kernel runs as machine code.
    """

    def __init__(
        self,
        variance: npt.ArrayLike,
        psd: npt.ArrayLike,
        order: int = 3,
        center: npt.ArrayLike = 0.0,
        initial_velocity_std: float = INITIAL_VELOCITY_STD,
        initial_acceleration_std: float = INITIAL_ACCELERATION_STD,
        lower: npt.ArrayLike | None = None,
        upper: npt.ArrayLike | None = None,
        adapt_time: float | None = None,
        release_time: float = MOVEMENT_DURATION,
        jit: bool | None = None,
    ) -> None:
        self.variance = np.broadcast_to(np.asarray(variance, dtype=float), (7,)).copy()
        self.psd = np.broadcast_to(np.asarray(psd, dtype=float), (7,)).copy()
        for name, arr in (("variance", self.variance), ("psd", self.psd)):
            if not np.all(np.isfinite(arr) & (arr > 0.0)):
                raise InputError(f"{name} must be positive and finite for every joint, got {arr}")
        if order not in (2, 3):
            raise InputError(f"order must be 2 or 3, got {order!r}")
        self.order = order
        self.center = np.broadcast_to(np.asarray(center, dtype=float), (7,)).copy()
        self._var = self.variance.tolist()
        self._prior = [1.0, initial_velocity_std**2, initial_acceleration_std**2][:order]
        if adapt_time is not None and not (isinstance(adapt_time, (int, float)) and 0.0 < adapt_time < math.inf):
            raise InputError(f"adapt_time must be a positive time [s] or None, got {adapt_time!r}")
        self.adapt_time = None if adapt_time is None else float(adapt_time)
        if not (isinstance(release_time, (int, float)) and 0.0 < release_time < math.inf):
            raise InputError(f"release_time must be a positive time [s], got {release_time!r}")
        self.release_time = float(release_time)
        self._layout = Layout(order)
        self._tri = triangle(order)
        self._buffers(lower, upper, jit)
        self._dt = None
        self.reset()

    def _buffers(self, lower, upper, jit) -> None:
        """The kernel and its zero-copy buffers."""
        lay = self._layout
        self._in = np.zeros(lay.size)  # the state (after the last update)
        self._params = np.zeros(_P_Q + 7 * lay.tri)
        self._meas = meas = np.zeros(_M_SIZE)
        self._pred, self._pred_w = np.zeros(lay.size), np.zeros(7)
        self._out, self._out_w = np.zeros(lay.size), np.zeros(7)
        meas[_M_CENTRE] = self.center
        meas[_M_R] = meas[_M_RR] = math.inf
        meas[_M_LO], meas[_M_HI] = -math.inf, math.inf
        if lower is not None and upper is not None:
            lo = np.broadcast_to(np.asarray(lower, dtype=float), (7,))
            hi = np.broadcast_to(np.asarray(upper, dtype=float), (7,))
            meas[_M_LO], meas[_M_HI] = lo, hi
            meas[_M_BOUNDED] = (hi - lo < 2.0 * math.pi - 1e-12).astype(float)
        fun, self.compiled = kernel(self.order, jit)
        self._fun = fun
        self._buf, self._trigger = fun.buffer()
        for i, a in enumerate((self._in, self._params, meas)):
            self._buf.set_arg(i, memoryview(a))
        for i, a in enumerate((self._pred, self._pred_w, self._out, self._out_w)):
            self._buf.set_res(i, memoryview(a))

    def _run(self) -> None:
        self._trigger()
        if self._buf.ret() != 0:
            raise SolverError("evaluation of the joint Kalman filter failed", solver="casadi",
                              backend_message=f"{self._fun.name()} returned {self._buf.ret()}")  # fmt: skip

    def reset(self) -> None:
        """Forget the state (the next measurement initialises the filter)."""
        self._started = False
        self._current = self._in  # the buffer that holds the current state
        self._angles = None
        self._in[self._layout.over] = 0.0
        self._reset_scale()

    def _reset_scale(self) -> None:
        lay, s = self._layout, self._in
        s[lay.scale] = 1.0  # process-noise scale per joint (adapt_time; 1: the prior's density)
        s[lay.nu] = 0.0  # running mean of the normalised innovations per joint
        s[lay.v] = -1.0  # running mean square of the innovations per joint [rad²] (-1: none yet)

    @property
    def scale(self) -> np.ndarray:
        """Process-noise scale per joint (7,): the density in use over the prior's (1 without ``adapt_time``)."""
        return self._current[self._layout.scale].copy()

    def _settle(self) -> None:
        """Make the current state the kernel's input (after a prediction alone)."""
        if self._current is not self._in:
            self._in[:] = self._current
            self._current = self._in

    def initialise(self, q: npt.ArrayLike, variance: npt.ArrayLike | None = None, keep_scale: bool = False) -> None:
        """Start at angles ``q`` [rad] at rest, with angle variance ``variance`` [rad²].

        ``keep_scale``: keep the adapted process noise (:attr:`scale`, and the
        innovations' mean square): the motion before a gap says how fast it
        goes after it. Otherwise (a first start, a switch to the mirror elbow,
        whose innovations before the switch came from the wrong candidate)
        the adaptation starts again from the prior.
        """
        lay, n = self._layout, self.order
        q = np.asarray(q, dtype=float).reshape(7)
        var = self.variance if variance is None else np.broadcast_to(np.asarray(variance, dtype=float), (7,))
        self._settle()
        if keep_scale:
            self._in[lay.nu] = 0.0  # the innovations' running mean starts again with the state
        else:
            self._reset_scale()
        mean = np.zeros((7, n))
        mean[:, 0] = q
        cov = np.zeros((7, lay.tri))
        cov[:, self._tri[0, 0]] = var
        for i in range(1, n):
            cov[:, self._tri[i, i]] = self._prior[i]
        self._in[lay.mean] = mean.reshape(-1)
        self._in[lay.cov] = cov.reshape(-1)
        self._started = True
        self._update(None, None, None, predict=False, adapt=False)  # the projection onto the limits

    def _coefficients(self, dt: float) -> None:
        """The kernel's constants of a time step ``dt`` [s]."""
        t = float(dt)
        self._dt = dt
        q1 = white_jerk_matrices(t, self.order)[1]
        qs = np.array([[s * q1[i, j] for i, j in self._upper()] for s in self.psd.tolist()])
        p = self._params
        p[0], p[1] = t, 0.5 * t * t
        p[_P_TOP] = MAX_VARIANCE / qs[:, 0]
        p[_P_Q:] = qs.reshape(-1)
        if self.adapt_time is not None:
            # Rate of the scale's log per unit of innovation correlation [1/sample], and the
            # largest scale: the one at which one step of process noise alone spreads the
            # angle by MAX_VARIANCE (the prediction then says nothing; no use going further).
            eta = min(1.0, t / self.adapt_time)
            beta = min(1.0, eta)  # weight of one sample in the running means
            # 1 / std of the running mean of white unit innovations: sqrt((2 - β) / β)
            gain = math.sqrt((2.0 - beta) / beta)
            self._meas[_M_CONSTANTS] = (eta, t / max(self.release_time, self.adapt_time), beta, gain)

    def _upper(self) -> list[tuple[int, int]]:
        return [(i, j) for i in range(self.order) for j in range(i, self.order)]

    def predict(self, dt: float) -> list[float]:
        """Propagate the state by ``dt`` [s].

        Returns:
            The predicted angles [rad], wrapped to the joints' ranges (7 floats).
        """
        if dt != self._dt:
            self._coefficients(dt)
        self._settle()
        meas = self._meas
        meas[_M_PREDICT] = 1.0
        meas[_M_ADAPT] = 0.0
        self._run()
        self._current = self._pred
        self._angles = self._pred_w.tolist()
        return self._angles

    def update(self, z, variance=None, rate_variance=None) -> list[float]:
        """Measurement update with closed-form angles ``z`` [rad], shape (7,), after :meth:`predict`
        (or without one: an update of the current state).

        Args:
            z: Measured angles [rad], (7,).
            variance: Their variance [rad²], (7,) (default: :attr:`variance`).
            rate_variance: Variance [(rad/s)²] per joint of the pseudo-measurement
                "the joint velocity is zero" after the angle update (see
                :meth:`update_rate`; ``None``: none).

        Returns:
            The filtered angles [rad], wrapped to the joints' ranges (7 floats).
        """
        meas = self._meas
        meas[_M_Z] = z
        meas[_M_R] = self._var if variance is None else variance
        try:
            return self._update(z, variance, rate_variance, predict=self._current is self._pred,
                                adapt=self._dt is not None and self.adapt_time is not None)  # fmt: skip
        finally:
            meas[_M_R] = math.inf

    def update_rate(self, variance) -> list[float]:
        """Pseudo-measurement "the joint velocity is zero" [rad/s], variance per joint [(rad/s)²].

        ``inf`` skips a joint. The angle variance is only reduced through its
        correlation with the velocity (no information on the angle itself).
        """
        self._settle()
        return self._update(None, None, variance, predict=False, adapt=False)

    def _update(self, z, variance, rate_variance, predict: bool, adapt: bool) -> list[float]:
        """Run the kernel from the state before the last prediction (``predict``) or the current one."""
        meas = self._meas
        if not predict:
            self._settle()
        if z is None:
            meas[_M_Z] = 0.0  # finite: the update is a no-op at an infinite variance
        meas[_M_PREDICT] = 1.0 if predict else 0.0
        meas[_M_ADAPT] = 1.0 if adapt else 0.0
        if rate_variance is not None:
            meas[_M_RR] = rate_variance
        try:
            self._run()
        finally:
            meas[_M_RR] = math.inf
        self._in[:] = self._out
        self._current = self._in
        self._angles = self._out_w.tolist()
        return self._angles

    @property
    def overshoot(self) -> np.ndarray:
        """See the class's attributes: distance [rad] beyond the limits before a projection, (7,) (a copy)."""
        return self._current[self._layout.over].copy()

    @property
    def limits(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(lower, upper, centre)`` [rad] (7,) each: the limits the state is projected onto
        (±inf: none) and the centres its angles are wrapped about."""
        meas = self._meas
        return meas[_M_LO].copy(), meas[_M_HI].copy(), self.center.copy()

    def angle_variances(self) -> list[float]:
        """Variance of each joint's angle in the current state [rad²] (7 floats; after
        :meth:`predict`, the prediction's ``P_k|k-1``)."""
        return self._current[self._layout.cov][:: self._layout.tri].tolist()

    def angles_floats(self) -> list[float]:
        """Filtered angles [rad], wrapped to the joints' ranges (plain floats)."""
        return list(self._angles)

    @property
    def mean(self) -> np.ndarray | None:
        """State mean (7, order) (a copy; ``None`` before the filter starts)."""
        if not self._started:
            return None
        return self._current[self._layout.mean].reshape(7, self.order).copy()

    @property
    def cov(self) -> np.ndarray | None:
        """State covariance (7, order, order) (a copy; ``None`` before the filter starts)."""
        if not self._started:
            return None
        p = self._current[self._layout.cov].reshape(7, self._layout.tri)
        out = np.empty((7, self.order, self.order))
        for (i, j), k in self._tri.items():
            out[:, i, j] = p[:, k]
        return out

    @property
    def started(self) -> bool:
        """Whether the filter has been initialised."""
        return self._started

    @property
    def angles(self) -> np.ndarray:
        """Filtered angles [rad], wrapped to the joints' ranges, shape (7,)."""
        return np.array(self._angles)

    @property
    def std(self) -> np.ndarray:
        """Standard deviation of the filtered angles [rad], shape (7,)."""
        p = self._current[self._layout.cov].reshape(7, self._layout.tri)
        return np.sqrt(p[:, 0])
