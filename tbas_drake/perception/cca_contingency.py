"""CcaContingency: which object moves with the body (the paper's contingency
check, Sec. III-B and Fig. 6).

Over a sliding window, the first canonical correlation between the hand's
motion, V_WG = (ẋ, ẏ, φ̇) of G in W, and each tracked object's motion (its
centre's velocity and its principal axis' angular velocity, both by finite
difference between frames) tells whether the object is held: any point of
a held object moves as r_a = r_o + R_o l, linear in the hand's motion.
"""

import copy
from dataclasses import dataclass, field, replace
import functools
import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import EventStatus, LeafSystem

from tbas_drake.core.config_checks import (
    at_least_fields,
    positive_fields,
    within_range,
)
from tbas_drake.core.hand_epoch import HAND_EPOCH_SIZE, read_epoch
from tbas_drake.core.messages import HAND_STATE_SIZE, Contingency, Observations
from tbas_drake.perception.hand_history import (
    HAND_POSE_SIZE,
    empty_hand_history,
    hand_pose_at,
    remember_hand,
)

# A sample: the hand's velocity (ẋ, ẏ, φ̇), then the object's.
_SAMPLE_SIZE = 2 * HAND_POSE_SIZE
# A slot of the window that holds no object.
_EMPTY_SLOT = -1
# The window holds this many samples beyond window_s / period_s, so that a
# full window is never short of one (the oldest is overwritten first).
_SPARE_SAMPLES = 2
# An object unseen for max_gap_frames frames and this much more is lost
# (frame times are sums of periods).
_GAP_SLACK_FRAMES = 0.5
# An increment spans its lag within this fraction of a period.
_SPAN_TOLERANCE_PERIODS = 0.5
# Times are sums of periods: compared with this tolerance.
_TIME_TOLERANCE_S = 1e-9
# A tiny floor relative to a block's variance keeps R invertible even with
# ridge = 0; a block of zeros still gets the smallest positive floor.
_RELATIVE_FLOOR = 1e-12
_SMALLEST_VARIANCE = 1e-300


def canonical_correlations(
    X: np.ndarray, Y: np.ndarray, *, ridge: float = 0.0
) -> np.ndarray:
    """Canonical correlations of samples X (n, p) and Y (n, q), largest
    first (min(p, q) values in [0, 1]).

    The windows are centred; each block is factored by a QR decomposition
    of the centred data stacked on sqrt(n·ridge)·I (so R'R = X'X + n·ridge·I,
    a ridge in the units of the data's variance); the correlations are the
    singular values of R_x^-T X'Y R_y^-1. A block without variance (a still
    object) gives correlations near 0 when ridge > 0, never a failure."""
    X = np.asarray(X, dtype=float)
    Y = np.asarray(Y, dtype=float)
    n, p = X.shape
    q = Y.shape[1]
    k = min(p, q)
    if n < 2:
        return np.zeros(k)
    if ridge > 0.0:
        return ridge_canonical_correlations([(X, Y)], ridge=ridge)[0]
    Xc, Yc, floor_x, floor_y, cross = _centred(X, Y)
    Rx = np.linalg.qr(
        np.vstack([Xc, np.sqrt(n * ridge + floor_x) * np.eye(p)]), mode="r"
    )
    Ry = np.linalg.qr(
        np.vstack([Yc, np.sqrt(n * ridge + floor_y) * np.eye(q)]), mode="r"
    )
    # M = Rx^-T (X'Y) Ry^-1; the blocks are tiny (3 x 3), so a general
    # solve is as exact as a triangular one and much cheaper here.
    left = np.linalg.solve(Rx.T, cross)
    M = np.linalg.solve(Ry.T, left.T).T
    rho = np.linalg.svd(M, compute_uv=False)[:k]
    return np.clip(rho, 0.0, 1.0)


def _centred(X: np.ndarray, Y: np.ndarray):
    """The centred blocks, their floors and X'Y (see
    canonical_correlations)."""
    # np.add.reduce is what mean() and np.sum() reduce with (the mean
    # divided by the count), without their per-call overhead (this runs
    # per object at every camera frame).
    n = len(X)
    Xc = X - np.add.reduce(X, axis=0) / n
    Yc = Y - np.add.reduce(Y, axis=0) / n
    floor_x = _RELATIVE_FLOOR * max(
        float(np.add.reduce(Xc**2, axis=None)), _SMALLEST_VARIANCE)
    floor_y = _RELATIVE_FLOOR * max(
        float(np.add.reduce(Yc**2, axis=None)), _SMALLEST_VARIANCE)
    return Xc, Yc, floor_x, floor_y, Xc.T @ Yc


def ridge_canonical_correlations(
    pairs: list, *, ridge: float
) -> list[np.ndarray]:
    """canonical_correlations(X, Y, ridge=ridge) with ridge > 0 for each
    (X, Y) of `pairs` (float64 arrays, n >= 2 rows; the blocks' shapes the
    same in every pair), with one stacked call of each linear-algebra
    routine for all of them (the same routine, matrix by matrix, so the
    same values as one call per pair).

    With a ridge the regularised Gram matrices X'X + n·ridge·I are well
    conditioned, so their Cholesky factors (L L' = R'R, the same R up to
    row signs) serve as well as the QR, for a fraction of the cost (this
    runs per object at every camera frame)."""
    count = len(pairs)
    p, q = pairs[0][0].shape[1], pairs[0][1].shape[1]
    gram_x = np.empty((count, p, p))
    gram_y = np.empty((count, q, q))
    crosses = np.empty((count, p, q))
    # The pairs of one length are centred and multiplied as one stack:
    # the same element-wise operations, row-by-row sums and matrix
    # products, block by block, as _centred's on each pair, in a few
    # calls instead of a dozen per pair.
    by_length: dict[int, list[int]] = {}
    for i, (X, _) in enumerate(pairs):
        by_length.setdefault(len(X), []).append(i)
    for n, members in by_length.items():
        X = np.array([pairs[i][0] for i in members], dtype=float)
        Y = np.array([pairs[i][1] for i in members], dtype=float)
        Xc = X - np.add.reduce(X, axis=1, keepdims=True) / n
        Yc = Y - np.add.reduce(Y, axis=1, keepdims=True) / n
        # (Each block's sum of squares alone: one contiguous block, as in
        # _centred.)
        squares_x, squares_y = Xc**2, Yc**2
        ridge_x = [
            n * ridge + _RELATIVE_FLOOR * max(
                float(np.add.reduce(block, axis=None)), _SMALLEST_VARIANCE)
            for block in squares_x
        ]
        ridge_y = [
            n * ridge + _RELATIVE_FLOOR * max(
                float(np.add.reduce(block, axis=None)), _SMALLEST_VARIANCE)
            for block in squares_y
        ]
        Xt = Xc.transpose(0, 2, 1)
        gram_x[members] = (
            Xt @ Xc + np.array(ridge_x)[:, None, None] * _identity(p))
        gram_y[members] = (
            Yc.transpose(0, 2, 1) @ Yc
            + np.array(ridge_y)[:, None, None] * _identity(q))
        crosses[members] = Xt @ Yc
    Lx = np.linalg.cholesky(gram_x)
    Ly = np.linalg.cholesky(gram_y)
    left = np.linalg.solve(Lx, crosses).transpose(0, 2, 1)
    M = np.linalg.solve(Ly, left).transpose(0, 2, 1)
    k = min(M.shape[1:])
    rho = np.linalg.svd(M, compute_uv=False)[:, :k]
    return list(np.clip(rho, 0.0, 1.0))


@functools.cache
def _identity(size: int) -> np.ndarray:
    """np.eye(size), made once (read only: callers scale a copy)."""
    identity = np.eye(size)
    identity.flags.writeable = False
    return identity


def _wrap_half_turn(angle):
    """An angle difference taken modulo π, into (-π/2, π/2]."""
    return -((np.pi / 2 - angle) % np.pi) + np.pi / 2


def _wrap_turn(angle):
    """An angle difference into [-π, π). (Not planar.wrap_angle: its
    interval and arithmetic differ in the last bit, and the samples must
    stay as they were.)"""
    return (angle + np.pi) % (2 * np.pi) - np.pi


def _hand_and_object(samples: np.ndarray):
    """A window's (n, 6) samples (or increments) as the hand's (n, 3) and
    the object's (n, 3)."""
    return samples[:, :HAND_POSE_SIZE], samples[:, HAND_POSE_SIZE:]


@dataclass
class CcaContingencyConfig:
    """The contingency check's tunable numbers (see CcaContingency)."""

    # The correlation is taken over the samples of the last window_s.
    window_s: float = 2.0
    # An object correlates with the hand at or above this ...
    threshold: float = 0.9
    # ... and is the tool once it has for sustain_s, alone.
    sustain_s: float = 0.3
    # The ridge added to each block's (scaled) variance: a still object
    # reads ~0.
    ridge: float = 0.02
    # The velocity increments are taken over this interval.
    increment_s: float = 0.1
    # Objects tracked at once (the window's slots).
    max_objects: int = 12
    # Frames an object may go unseen and still give a sample across them.
    max_gap_frames: int = 3
    # The fewest samples (and increments) a correlation is taken of.
    min_samples: int = 8
    # Nominal scales of (ẋ, ẏ) and of φ̇: channels are divided by them
    # before the ridge is added, so the ridge means the same for both.
    linear_speed_scale_m_s: float = 0.1
    angular_speed_scale_rad_s: float = 1.0

    def problems(self) -> list[str]:
        """One line per invalid field (empty when all are valid)."""
        return [
            *positive_fields(self, "window_s", "increment_s",
                              "linear_speed_scale_m_s",
                              "angular_speed_scale_rad_s"),
            *at_least_fields(self, 0, "sustain_s", "ridge",
                              "max_gap_frames"),
            *at_least_fields(self, 1, "max_objects"),
            # (A correlation needs two samples.)
            *at_least_fields(self, 2, "min_samples"),
            *within_range("threshold", self.threshold, 0, 1,
                          high_included=True),
        ]

    def sample_scale(self) -> np.ndarray:
        """The scale of each of a sample's channels (hand, then object)."""
        velocity_scale = np.array([
            self.linear_speed_scale_m_s,
            self.linear_speed_scale_m_s,
            self.angular_speed_scale_rad_s,
        ])
        return np.tile(velocity_scale, 2)


@dataclass
class CcaState:
    """Fixed-size windows, one slot per tracked object."""

    # Recent hand poses, to pair each frame with the hand at its time.
    hand_times: np.ndarray  # (K,)
    hand_poses: np.ndarray  # (K, 3)
    slot_ids: np.ndarray  # (M,) object id or -1
    slot_is_self: np.ndarray  # (M,) bool
    sample_times: np.ndarray  # (M, N), nan = empty
    samples: np.ndarray  # (M, N, 6): hand (3) and object (3) velocities
    head: np.ndarray  # (M,) next write index
    last_time: np.ndarray  # (M,) time of the object's previous frame
    last_center: np.ndarray  # (M, 2)
    last_angle: np.ndarray  # (M,)
    last_hand_pose: np.ndarray  # (M, 3)
    above_since: np.ndarray  # (M,) nan while below the threshold
    contingency: Contingency = field(default_factory=Contingency)
    last_frame_s: float = -math.inf  # the last frame whose samples were added
    epoch: int = 0  # the hand's (core/hand_epoch.py)

    def __deepcopy__(self, memo):
        # Drake copies abstract state twice per update. step() copies every
        # array before it writes and builds a new Contingency, so a copy
        # may share the values (arrays included) with the original.
        return copy.copy(self)


class CcaContingency(LeafSystem):
    """Judges which tracked object is the tool.

    At each camera frame (same period and offset as the segmenter; the
    observations read at t are the previous frame's, paired exactly with
    the hand pose stored at that frame's time) each object gets a sample:
    (hand velocity, object velocity) as finite differences over the same
    interval, the object's axis angle unwrapped modulo π. Its correlation is
    the first canonical correlation over the last `window_s` (after scaling
    the channels and a ridge `ridge`, so a still object reads ~0).

    CCA is computed on the velocity increments over `increment_s` (v(t) −
    v(t − increment_s), for hand and object alike), not on the velocities
    themselves: velocities are smooth, so a window of them holds few
    independent samples and two unrelated motions (the hand's swing and the
    distractor's circle) often correlate by chance at 0.6-0.8. Increments
    pre-whiten the series (the classic remedy for spurious correlation of
    autocorrelated series); a held object's increments are still linear in
    the hand's (to first order), so the tool keeps ρ ≈ 1 while the
    distractor's chance correlation falls to ~0.2.

    The tool is the one object, not self, whose correlation stays at or
    above `threshold` for `sustain_s` while no other object does; while two
    objects qualify (e.g. a box moving in step with the hand) the judgement
    waits. Once chosen, the tool stays chosen, until a new epoch on the
    optional `hand_epoch` input (the hand took or let go of an object)
    starts the judgement afresh.

    .. pydrake_system::

        name: CcaContingency
        input_ports:
        - observations
        - hand_state
        - hand_epoch (optional)
        output_ports:
        - contingency
    """

    def __init__(
        self,
        *,
        period_s: float,
        offset_s: float = 0.0,
        config: CcaContingencyConfig | None = None,
    ):
        super().__init__()
        config = config or CcaContingencyConfig()
        if config.problems():
            raise ValueError("; ".join(config.problems()))
        self._config = config
        self._period_s = period_s
        self._window_s = config.window_s
        self._threshold = config.threshold
        self._sustain_s = config.sustain_s
        self._ridge = config.ridge
        self._sample_scale = config.sample_scale()
        self._max_gap_s = (
            (config.max_gap_frames + _GAP_SLACK_FRAMES) * period_s
        )
        self._min_samples = config.min_samples
        self._increment_frames = max(
            1, int(round(config.increment_s / period_s))
        )
        self._increment_span_s = self._increment_frames * period_s
        self._capacity = (
            int(np.ceil(config.window_s / period_s)) + _SPARE_SAMPLES
        )
        self._max_objects = config.max_objects
        self._observations = self.DeclareAbstractInputPort(
            "observations", AbstractValue.Make(Observations())
        )
        self._hand_state = self.DeclareVectorInputPort(
            "hand_state", HAND_STATE_SIZE
        )
        self._hand_epoch = self.DeclareVectorInputPort(
            "hand_epoch", HAND_EPOCH_SIZE
        )
        self._state = self.DeclareAbstractState(
            AbstractValue.Make(self._initial_state())
        )
        self.DeclarePeriodicUnrestrictedUpdateEvent(
            period_sec=period_s, offset_sec=offset_s, update=self._update
        )
        self.DeclareAbstractOutputPort(
            "contingency",
            lambda: AbstractValue.Make(Contingency()),
            self._calc_contingency,
            prerequisites_of_calc={self.all_state_ticket()},
        )

    def _initial_state(self, epoch: int = 0) -> CcaState:
        M, N = self._max_objects, self._capacity
        hand_times, hand_poses = empty_hand_history()
        return CcaState(
            hand_times=hand_times,
            hand_poses=hand_poses,
            slot_ids=np.full(M, _EMPTY_SLOT),
            slot_is_self=np.zeros(M, bool),
            sample_times=np.full((M, N), np.nan),
            samples=np.zeros((M, N, _SAMPLE_SIZE)),
            head=np.zeros(M, int),
            last_time=np.full(M, np.nan),
            last_center=np.zeros((M, 2)),
            last_angle=np.zeros(M),
            last_hand_pose=np.zeros((M, HAND_POSE_SIZE)),
            above_since=np.full(M, np.nan),
            epoch=epoch,
        )

    def _calc_contingency(self, context, output):
        state = context.get_abstract_state(self._state).get_value()
        output.set_value(state.contingency)

    def _update(self, context, state):
        s = context.get_abstract_state(self._state).get_value()
        epoch = read_epoch(self._hand_epoch, context).index
        if epoch != s.epoch:
            s = self._initial_state(epoch)
        new = self.step(
            s,
            self._observations.Eval(context),
            self._hand_state.Eval(context)[:HAND_POSE_SIZE],
            context.get_time(),
        )
        state.get_mutable_abstract_state(self._state).set_value(new)
        return EventStatus.Succeeded()

    # --- the pure step (tests call it) -----------------------------------

    def step(
        self,
        s: CcaState,
        observations: Observations,
        hand_pose: np.ndarray,
        t: float,
    ) -> CcaState:
        t_obs = observations.time_s
        fresh = (t_obs >= 0 and not observations.frame_dropped
                 and t_obs != s.last_frame_s)
        if not fresh and s.contingency.tool_id >= 0:
            # Once the tool is found the correlations change only with new
            # frames (at the watch rate, a third of the updates): remember
            # the hand and keep the judgement.
            s = replace(s, hand_times=s.hand_times.copy(order="K"),
                        hand_poses=s.hand_poses.copy(order="K"))
            remember_hand(s.hand_times, s.hand_poses, hand_pose, t)
            return s
        s = replace(
            s,
            **{
                k: getattr(s, k).copy(order="K")
                for k in (
                    "hand_times",
                    "hand_poses",
                    "slot_ids",
                    "slot_is_self",
                    "sample_times",
                    "samples",
                    "head",
                    "last_time",
                    "last_center",
                    "last_angle",
                    "last_hand_pose",
                    "above_since",
                )
            },
        )
        remember_hand(s.hand_times, s.hand_poses, hand_pose, t)
        if t_obs >= 0 and not observations.frame_dropped:
            frame_hand_pose = hand_pose_at(s.hand_times, s.hand_poses, t_obs)
            if frame_hand_pose is not None:
                self._add_samples(s, observations, frame_hand_pose)
                s.last_frame_s = t_obs
        return self._judge(s, t)

    def _slot(self, s: CcaState, obj_id: int, is_self: bool) -> int | None:
        found = (s.slot_ids == obj_id).nonzero()[0]
        if found.size:
            return int(found[0])
        free = (s.slot_ids < 0).nonzero()[0]
        if not free.size:
            return None
        k = int(free[0])
        s.slot_ids[k] = obj_id
        s.slot_is_self[k] = is_self
        return k

    def _add_samples(
        self, s: CcaState, observations: Observations, hand_pose: np.ndarray
    ):
        t = observations.time_s
        for obj in observations.objects:
            k = self._slot(s, obj.id, obj.is_self)
            if k is None:
                continue
            gap = t - s.last_time[k]
            if np.isfinite(gap) and 0 < gap <= self._max_gap_s:
                # The hand's change, then the object's, filled in place
                # (the same values as stacking them, in fewer calls).
                change = np.empty(_SAMPLE_SIZE)
                change[:2] = hand_pose[:2] - s.last_hand_pose[k, :2]
                change[2] = _wrap_turn(hand_pose[2] - s.last_hand_pose[k, 2])
                change[3:5] = obj.center_W - s.last_center[k]
                change[5] = _wrap_half_turn(
                    obj.axis_angle_rad - s.last_angle[k]
                )
                i = s.head[k]
                s.samples[k, i] = change / gap / self._sample_scale
                s.sample_times[k, i] = t
                s.head[k] = (i + 1) % self._capacity
            s.last_time[k] = t
            s.last_center[k] = obj.center_W
            s.last_angle[k] = obj.axis_angle_rad
            s.last_hand_pose[k] = hand_pose

    def correlation(self, s: CcaState, k: int, t: float) -> float:
        """The first canonical correlation of object slot k's window: of
        the velocity increments over `increment_s` (see the class doc)."""
        increments = self._increments(s, k, t)
        if increments is None:
            return 0.0
        rho = canonical_correlations(*_hand_and_object(increments),
                                     ridge=self._ridge)
        return float(rho[0])

    def _increments(self, s: CcaState, k: int, t: float):
        """Slot k's velocity increments over `increment_s` in the window,
        or None when there are too few for a correlation (it reads 0)."""
        times = s.sample_times[k]
        # (1-D: .nonzero() is np.flatnonzero without its wrappers.)
        recent = (
            times >= t - self._window_s - _TIME_TOLERANCE_S
        ).nonzero()[0]
        if recent.size < self._min_samples:
            return None
        times = times[recent]
        order = times.argsort()
        window, times = s.samples[k][recent[order]], times[order]
        lag = self._increment_frames
        spans = times[lag:] - times[:-lag]
        usable = np.abs(spans - self._increment_span_s) < (
            _SPAN_TOLERANCE_PERIODS * self._period_s
        )
        increments = (window[lag:] - window[:-lag])[usable]
        if len(increments) < self._min_samples:
            return None
        return increments

    def _correlations(self, s: CcaState, slots, t: float) -> list[float]:
        """correlation(s, k, t) for each slot k, the CCAs all at once."""
        increments = [self._increments(s, k, t) for k in slots]
        windows = [i for i in increments if i is not None]
        if self._ridge > 0.0 and windows:
            first = iter(
                ridge_canonical_correlations(
                    [_hand_and_object(i) for i in windows], ridge=self._ridge
                )
            )
        else:
            first = (
                canonical_correlations(*_hand_and_object(i),
                                       ridge=self._ridge)
                for i in windows
            )
        return [0.0 if i is None else float(next(first)[0]) for i in increments]

    def _judge(self, s: CcaState, t: float) -> CcaState:
        previous = s.contingency
        ids, correlations = [], []
        slots = (s.slot_ids >= 0).nonzero()[0]
        for k, rho in zip(slots, self._correlations(s, slots, t)):
            ids.append(int(s.slot_ids[k]))
            correlations.append(rho)
            if rho >= self._threshold and not s.slot_is_self[k]:
                if np.isnan(s.above_since[k]):
                    s.above_since[k] = t
            else:
                s.above_since[k] = np.nan
        tool_id, detected_at = previous.tool_id, previous.detected_at_s
        if tool_id < 0:
            qualifying = [
                k
                for k in slots
                if not np.isnan(s.above_since[k])
            ]
            sustained = [
                k
                for k in qualifying
                if t - s.above_since[k] >= self._sustain_s - _TIME_TOLERANCE_S
            ]
            if len(sustained) == 1 and len(qualifying) == 1:
                tool_id, detected_at = int(s.slot_ids[sustained[0]]), t
        s.contingency = Contingency(
            time_s=t,
            object_ids=ids,
            correlations=correlations,
            tool_id=tool_id,
            detected_at_s=detected_at,
        )
        return s


def AddCcaContingency(
    builder,
    observations_port,
    hand_state_port,
    *,
    rate_hz: float,
    name: str = "cca_contingency",
    config: CcaContingencyConfig | None = None,
) -> CcaContingency:
    system = builder.AddNamedSystem(
        name, CcaContingency(period_s=1.0 / rate_hz, config=config)
    )
    builder.Connect(observations_port, system.GetInputPort("observations"))
    builder.Connect(hand_state_port, system.GetInputPort("hand_state"))
    return system
