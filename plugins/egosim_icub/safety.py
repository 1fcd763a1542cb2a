"""The safety layer every iCub command passes through: hardware-agnostic, deterministic, testable without a robot.

Given a retargeted clip (degrees, the retargeter's joint order) it plans the whole stream a robot would receive:
an approach from the robot's current pose to the clip's first frame, the clip, and the way back to a home pose.

1. **Limits with a margin**: targets are clamped to [min + margin, max − margin] of the robot's table (`limits`).
2. **Time-scaling before clipping**: when the clip asks for more velocity or acceleration than the limits allow,
   the whole clip is slowed down (up to `max_time_scale`) instead of clipping its peaks; the factor is reported.
3. **Rate limiting** of what is left: each streamed sample's velocity is chosen inside a window that keeps
   |velocity| ≤ v_max, |Δvelocity| ≤ a_max·dt and, per joint, leaves room to brake to a stop (at a_max) before
   the position limit. Braking is always inside the next window, so the limits hold for every sample by
   construction (proof in docs/embodiments/icub.md).
   **Jerk** is limited where the stream is planned, not in the filter (a jerk-bounded window would lag the clip
   and break the braking proof): the time-scaled clip is smoothed only where its jerk is over the limit
   (`limit_jerk`, the largest change reported), and approach and return home follow quintic (minimum-jerk)
   profiles sized to the velocity cap and the acceleration and jerk limits (`quintic_transfer`). What a rule
   still changes (a clamp, a brake) can jerk; those joint-samples are counted (`jerk_limit_exceeded`).
4. **Self-collision**: a candidate sample is only accepted if the robot can brake to a stop from it without a
   hand coming closer than `clearance_m` to the body (`collision.SelfCollision`). Otherwise the robot brakes along
   the previously accepted stopping path, which was checked the same way: every emitted sample is collision-free.
5. The clip is followed sample by sample (each command is the target when the window allows it). Approach and
   return home move to a fixed target at rest, at `approach_speed_fraction` of the velocity limits.

Every joint of every sample carries the rules that changed it (bit flags, names in `RULES`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from .limits import BY_NAME

POSITION, VELOCITY, ACCELERATION, SELF_COLLISION = 1, 2, 4, 16
RULES: dict[int, str] = {
    POSITION: "position_limit",
    VELOCITY: "velocity_limit",
    ACCELERATION: "acceleration_limit",
    SELF_COLLISION: "self_collision",
}
PHASES = ("approach", "clip", "home")


class SafetyError(Exception):
    """The stream cannot be made safe (e.g. the robot starts with a hand against its body)."""


def rule_names(mask: int) -> list[str]:
    return [name for bit, name in RULES.items() if mask & bit]


@dataclass(frozen=True)
class SafetyConfig:
    margin_deg: float = 3.0
    speed_fraction: float = 1.0
    max_time_scale: float = 4.0
    clearance_m: float = 0.02
    approach_speed_fraction: float = 0.25
    return_home: bool = True

    def validate(self) -> None:
        from egosim.errors import InputError

        checks = {
            "margin_deg": 0.0 <= self.margin_deg <= 10.0,
            "speed_fraction": 0.0 < self.speed_fraction <= 1.0,
            "max_time_scale": 1.0 <= self.max_time_scale <= 20.0,
            "clearance_m": 0.0 <= self.clearance_m <= 0.2,
            "approach_speed_fraction": 0.0 < self.approach_speed_fraction <= 1.0,
        }
        bad = [k for k, ok in checks.items() if not ok]
        if bad:
            raise InputError(
                f"icub safety option(s) out of range: {', '.join(f'{k}={getattr(self, k)!r}' for k in bad)} "
                "(margin_deg 0..10, speed_fraction (0, 1], max_time_scale 1..20, clearance_m 0..0.2, "
                "approach_speed_fraction (0, 1])"
            )

    def to_dict(self) -> dict[str, float | bool]:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


@dataclass(frozen=True)
class JointLimits:
    """Per-joint limits the stream must keep (degrees), in `names` order: position already inside the margin."""

    names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    vmax: np.ndarray
    amax: np.ndarray
    jmax: np.ndarray

    @classmethod
    def for_joints(cls, names: Sequence[str], config: SafetyConfig) -> JointLimits:
        axes = [BY_NAME[n] for n in names]
        lo = np.array([a.min_deg for a in axes]) + config.margin_deg
        hi = np.array([a.max_deg for a in axes]) - config.margin_deg
        f = config.speed_fraction
        return cls(
            names=tuple(names),
            lower=lo,
            upper=hi,
            vmax=f * np.array([a.max_vel_deg_s for a in axes]),
            amax=f * np.array([a.max_acc_deg_s2 for a in axes]),
            jmax=f * np.array([a.max_jerk_deg_s3 for a in axes]),
        )


def braking_speed(room: np.ndarray, step: np.ndarray, dt: float) -> np.ndarray:
    """The largest speed v ≥ 0 from which, moving v·dt now and then losing `step` of speed per sample, the
    joint stops within `room` (≥ 0; 0 where room < 0). Exact for the discrete stream."""
    room = np.maximum(room, 0.0)
    n = np.floor((-1.0 + np.sqrt(1.0 + 8.0 * room / (dt * step))) / 2.0)
    v = room / (dt * (n + 1.0)) + step * n / 2.0
    return np.minimum(v, (n + 1.0) * step)


def time_scale(targets: np.ndarray, dt: float, limits: JointLimits) -> dict[str, float]:
    """How much slower the clip must run for its velocities and accelerations to fit the limits (≥ 1 each);
    jerk for the report only (a retargeted clip's jerk is mostly frame-to-frame noise, which would always ask
    for the largest slow-down)."""
    out = {"velocity": 1.0, "acceleration": 1.0, "jerk": 1.0}
    if len(targets) > 1:
        v = np.abs(np.diff(targets, axis=0)) / dt
        out["velocity"] = max(1.0, float((v / limits.vmax).max()))
    if len(targets) > 2:
        a = np.abs(np.diff(targets, 2, axis=0)) / dt**2
        out["acceleration"] = max(1.0, float(np.sqrt((a / limits.amax).max())))
    if len(targets) > 3:
        j = np.abs(np.diff(targets, 3, axis=0)) / dt**3
        out["jerk"] = max(1.0, float(np.cbrt((j / limits.jmax).max())))
    return out


def resample(targets: np.ndarray, scale: float) -> np.ndarray:
    """The clip played `scale` times slower at the same sample rate, on a cubic spline through the frames:
    velocities shrink by 1/scale and accelerations by 1/scale² (linear interpolation would leave a velocity step
    at every frame, shape-preserving PCHIP bends harder near every extremum). A spline can overshoot a frame
    slightly; `plan_stream` clamps the result to the limits again."""
    n = len(targets)
    if scale <= 1.0 or n < 2:
        return targets.copy()
    from scipy.interpolate import CubicSpline

    src = np.minimum(np.arange(int(np.floor((n - 1) * scale + 1e-9)) + 1) / scale, n - 1)
    return CubicSpline(np.arange(n), targets, axis=0)(src)


def limit_jerk(targets: np.ndarray, dt: float, jmax: np.ndarray, max_passes: int = 400) -> tuple[np.ndarray, dict]:
    """The clip smoothed where (and only where) its jerk exceeds `jmax`: each pass replaces the samples around
    every over-limit third difference by a 5-tap binomial average of their neighbours (ends held by repetition).
    A binomial average is a convex combination of shifted copies, so it never leaves the position limits, and
    it damps the frame-to-frame noise that carries most of a retargeted clip's jerk while leaving slow motion
    alone. Returns the smoothed clip and what it changed."""
    x = np.array(targets, float, copy=True)
    report = {"jerk_smoothing_passes": 0, "jerk_smoothed_values": 0, "jerk_smoothing_max_deg": 0.0, "jerk_over_limit_after_smoothing": 0}
    if len(x) < 4:
        return x, report
    bound = jmax * dt**3 * (1.0 - 1e-6)  # third difference allowed per sample
    touched = np.zeros(x.shape, bool)
    for passes in range(1, max_passes + 1):
        over = np.abs(np.diff(x, 3, axis=0)) > bound  # (T-3, J): over[i] involves samples i..i+3
        if not over.any():
            break
        region = np.zeros(x.shape, bool)
        for k in range(4):
            region[k : k + len(over)] |= over
        pad = np.concatenate([x[:1], x[:1], x, x[-1:], x[-1:]])
        smooth = (pad[:-4] + 4 * pad[1:-3] + 6 * pad[2:-2] + 4 * pad[3:-1] + pad[4:]) / 16.0
        x = np.where(region, smooth, x)
        touched |= region
        report["jerk_smoothing_passes"] = passes
    report["jerk_smoothed_values"] = int(touched.sum())
    report["jerk_smoothing_max_deg"] = float(np.abs(x - targets).max())
    report["jerk_over_limit_after_smoothing"] = int(np.count_nonzero(np.abs(np.diff(x, 3, axis=0)) > jmax * dt**3))
    return x, report


def _within_rates(history: np.ndarray, path: np.ndarray, dt: float, vcap: np.ndarray, limits: JointLimits) -> bool:
    """Whether `path`, streamed after the samples `history` (the last three) and then held, keeps |velocity| ≤
    vcap, |acceleration| ≤ a_max and |jerk| ≤ j_max as the stream measures them (finite differences)."""
    seq = np.vstack([history, path, path[-1:], path[-1:]])
    return bool(
        np.all(np.abs(np.diff(seq, axis=0)[2:]) <= vcap * (1 + 1e-9) * dt)
        and np.all(np.abs(np.diff(seq, 2, axis=0)[1:]) <= limits.amax * (1 - 1e-9) * dt**2)
        and np.all(np.abs(np.diff(seq, 3, axis=0)) <= limits.jmax * (1 - 1e-9) * dt**3)
    )


def smooth_stop(c: np.ndarray, v: np.ndarray, a: np.ndarray, dt: float, limits: JointLimits) -> np.ndarray | None:
    """Samples that bring a moving stream to rest wherever it stops: the per-sample velocity follows a cubic
    from (v, a) to (0, 0) — in the stream's own discrete terms, so the first step continues its acceleration —
    over the shortest duration (one-sample steps) that keeps the rate limits (velocity: the hard one). None when
    nothing up to 10 s fits."""
    history = np.array([c - 2 * v * dt + a * dt * dt, c - v * dt, c])
    for n in range(2, int(10.0 / dt) + 1):
        T = n * dt
        tau = np.arange(1, n + 1)[:, None] / n
        speed = v * (1 - 3 * tau**2 + 2 * tau**3) + a * T * (tau - 2 * tau**2 + tau**3)  # Hermite, ends (0, 0)
        x = c + np.cumsum(speed, axis=0) * dt
        if _within_rates(history, x, dt, limits.vmax, limits):
            return x
    return None


def quintic_transfer(
    c: np.ndarray, v: np.ndarray, a: np.ndarray, target: np.ndarray, dt: float, cap: np.ndarray, limits: JointLimits
) -> np.ndarray | None:
    """Samples (after the current one) that take the stream to rest at `target`: a moving stream first comes to
    rest (`smooth_stop`), then one quintic per joint from rest to rest (the minimum-jerk profile
    10τ³ − 15τ⁴ + 6τ⁵), all joints arriving together, with the shortest duration (10 % steps) whose samples keep
    |velocity| ≤ cap, |acceleration| ≤ a_max and |jerk| ≤ j_max. None when nothing fits (the caller's filter
    then transfers alone)."""
    stop = np.empty((0, len(c)))
    if np.any(v) or np.any(a):
        stop = smooth_stop(c, v, a, dt, limits)
        if stop is None:
            return None
        c = stop[-1]
    history = np.array([c, c, c])
    d = np.abs(target - c)
    if float(d.max()) < 1e-9:
        return stop
    # Peak velocity 1.875 D/T, acceleration 5.774 D/T², jerk 60 D/T³: the shortest T for each, then search.
    duration = max(float(np.max(1.875 * d / cap)), float(np.max(np.sqrt(5.774 * d / limits.amax))), float(np.max(np.cbrt(60.0 * d / limits.jmax))))
    for _ in range(100):
        n = max(int(np.ceil(duration / dt - 1e-9)), 2)
        tau = np.arange(1, n + 1)[:, None] / n
        path = c + (target - c) * (10 * tau**3 - 15 * tau**4 + 6 * tau**5)
        if _within_rates(history, path, dt, cap, limits):
            return np.vstack([stop, path])
        duration = n * dt * 1.1
    return None


@dataclass
class Stream:
    """The planned command stream: one row per sample at `dt`, positions in degrees."""

    names: tuple[str, ...]
    dt: float
    positions: np.ndarray  # (N, J)
    rules: np.ndarray  # (N, J) bit flags of the rules that changed each value
    phases: np.ndarray  # (N,) index into PHASES
    clip_time: np.ndarray  # (N,) session time of the clip frame tracked (NaN outside the clip)
    report: dict = field(default_factory=dict)

    @property
    def times(self) -> np.ndarray:
        return np.arange(len(self.positions)) * self.dt


class StreamFilter:
    """Sample-by-sample rate limiter with the braking and self-collision invariants (see the module doc)."""

    def __init__(self, limits: JointLimits, dt: float, collision=None, clearance_m: float = 0.02) -> None:
        self.lim, self.dt = limits, float(dt)
        self.collision, self.clearance = collision, float(clearance_m)
        self.step_v = limits.amax * self.dt  # speed change allowed per sample
        self.c = np.zeros(len(limits.names))
        self.v = np.zeros_like(self.c)
        self.a = np.zeros_like(self.c)
        self._path: list[np.ndarray] | None = None  # the checked stopping path from the current state
        self._known: tuple[np.ndarray, float] | None = None  # the last pose whose clearance was computed
        self.collision_fallbacks = 0
        self.jerk_exceeded = 0
        self.min_clearance = np.inf
        self.collision_checks = 0

    def reset(self, position_deg: np.ndarray) -> None:
        """Start at rest at a measured pose: inside the limits (else only motion back inside is allowed) and
        with both hands clear of the body, or `SafetyError`."""
        self.c = np.asarray(position_deg, float).copy()
        self.v[:] = 0.0
        self.a[:] = 0.0
        if self.collision is not None:
            d = self._clearance(self.c)
            if d < self.clearance:
                hand, link, dist = self.collision.closest_pair(np.deg2rad(self.c))
                raise SafetyError(
                    f"the robot's current pose has {hand} {dist * 1000:.0f} mm from {link} (minimum "
                    f"{self.clearance * 1000:.0f} mm); move it clear before streaming"
                )
        self._path = [self.c.copy()]

    def _clearance(self, c_deg: np.ndarray) -> float:
        self.collision_checks += 1
        return self.collision.clearance_of(np.deg2rad(c_deg))

    def _stopping_path(self, c: np.ndarray, v: np.ndarray) -> list[np.ndarray]:
        path = [c.copy()]
        v = v.copy()
        while np.any(v != 0.0):
            v = np.sign(v) * np.maximum(np.abs(v) - self.step_v, 0.0)
            c = c + v * self.dt
            path.append(c.copy())
        return path

    def _path_is_clear(self, path: list[np.ndarray]) -> bool:
        """Every state at least `clearance` from the body; states the Lipschitz bound proves clear are skipped.
        The bound holds from any pose whose clearance was computed, so the last one computed (`_known`, carried
        from sample to sample) serves until the motion since then could have used up its margin."""
        lowest = np.inf
        if self._known is None:
            self._known = (path[0], self._clearance(path[0]))
        ref, ref_d = self._known
        for state in path:
            # No surface point moves farther than lever_i per radian of joint i (`SelfCollision.levers`).
            bound = ref_d - float(self.collision.levers @ np.abs(np.deg2rad(state - ref)))
            if bound >= self.clearance:
                continue
            ref, ref_d = state, self._clearance(state)
            self._known = (ref, ref_d)
            if ref_d < self.clearance:
                return False
            lowest = min(lowest, ref_d)
        self.min_clearance = min(self.min_clearance, lowest)  # of the samples checked exactly that may be emitted
        return True

    def step(self, target: np.ndarray, speed_cap: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Advance one sample towards `target` (deg); returns the command and its rule flags."""
        lim, dt, u = self.lim, self.dt, self.step_v
        rules = np.zeros(len(target), dtype=np.int64)
        clamped = np.clip(target, lim.lower, lim.upper)
        rules[clamped != target] |= POSITION
        e = clamped - self.c
        if speed_cap is None:  # follow the (time-scaled) clip: be at the target next sample if the window allows
            track = e / dt
        else:  # transfer to a fixed target: arrive at rest without overshooting it, at most at `speed_cap`
            track = np.clip(np.sign(e) * braking_speed(np.abs(e), u, dt), -speed_cap, speed_cap)
        up_brake = braking_speed(lim.upper - self.c, u, dt)
        down_brake = braking_speed(self.c - lim.lower, u, dt)
        lo = np.maximum.reduce([self.v - u, -lim.vmax, -down_brake])
        hi = np.minimum.reduce([self.v + u, lim.vmax, up_brake])
        brake = np.sign(self.v) * np.maximum(np.abs(self.v) - u, 0.0)
        lo, hi = np.minimum(lo, brake), np.maximum(hi, brake)  # rounding never leaves braking out
        v = np.clip(track, lo, hi)
        bound = v != track
        rules[bound & ((v == -lim.vmax) | (v == lim.vmax))] |= VELOCITY
        rules[bound & ((v == self.v - u) | (v == self.v + u))] |= ACCELERATION
        rules[bound & ((v == up_brake) | (v == -down_brake))] |= POSITION
        candidate = self.c + v * dt
        if self.collision is not None:
            path = self._stopping_path(candidate, v)
            if not self._path_is_clear(path):
                # Brake along the stopping path checked at the previous sample (at rest: stay).
                prev = self._path or [self.c.copy()]
                candidate, path = (prev[1], prev[1:]) if len(prev) > 1 else (self.c.copy(), [self.c.copy()])
                v = brake
                rules |= SELF_COLLISION
                self.collision_fallbacks += 1
            self._path = path
        a = (v - self.v) / dt
        self.jerk_exceeded += int(np.count_nonzero(np.abs(a - self.a) > lim.jmax * dt + 1e-9))
        self.c, self.v, self.a = candidate, v, a
        return candidate.copy(), rules

    def at_rest_on(self, target: np.ndarray, tol: float = 1e-6) -> bool:
        return bool(np.all(np.abs(self.c - target) <= tol) and np.all(np.abs(self.v) <= tol))


def plan_stream(
    clip_deg: np.ndarray,
    fps: float,
    names: Sequence[str],
    config: SafetyConfig,
    start_deg: np.ndarray,
    home_deg: np.ndarray,
    collision=None,
    smooth_jerk: bool = True,
) -> Stream:
    """The full stream: approach from `start_deg` to the clip's first frame, the (time-scaled, jerk-limited)
    clip, home. `smooth_jerk=False` streams the clip as given (a reviewed plan being replayed)."""
    clip_deg = np.asarray(clip_deg, float)
    if clip_deg.ndim != 2 or clip_deg.shape[1] != len(names) or len(clip_deg) == 0:
        raise ValueError(f"clip must be (T, {len(names)}) degrees, got {clip_deg.shape}")
    if not np.isfinite(clip_deg).all():
        raise SafetyError("the clip has non-finite joint values")
    dt = 1.0 / float(fps)
    limits = JointLimits.for_joints(names, config)
    targets = np.clip(clip_deg, limits.lower, limits.upper)
    needed = time_scale(targets, dt, limits)
    # 1 % headroom: a clip slowed to exactly its limit would touch it on rounding. The interpolated clip can
    # bend harder between frames than the frames' own differences say: check it and slow down further.
    wanted = max(needed["velocity"], needed["acceleration"])
    scale = min(wanted * 1.01, config.max_time_scale) if wanted > 1.0 + 1e-9 else 1.0
    scaled = np.clip(resample(targets, scale), limits.lower, limits.upper)
    for _ in range(4):
        again = time_scale(scaled, dt, limits)
        more = max(again["velocity"], again["acceleration"])
        if more <= 1.0 + 1e-9 or scale >= config.max_time_scale:
            break
        scale = min(scale * more * 1.01, config.max_time_scale)
        scaled = np.clip(resample(targets, scale), limits.lower, limits.upper)
    scaled, jerk_report = limit_jerk(scaled, dt, limits.jmax, max_passes=400 if smooth_jerk else 0)
    raw = resample(clip_deg, scale)
    scaled_clamped = (raw < limits.lower) | (raw > limits.upper)  # the clip asked for more than the limits
    home = np.clip(np.asarray(home_deg, float), limits.lower, limits.upper)

    filt = StreamFilter(limits, dt, collision, config.clearance_m)
    filt.reset(start_deg)
    cap = limits.vmax * config.approach_speed_fraction
    rows, masks, phases, clip_t = [], [], [], []

    blocked: dict[str, float] = {}

    def transfer(target: np.ndarray, phase: int) -> None:
        """Move to `target` and stop, on a quintic profile where one fits; where a hand would hit the body on the
        way the robot stops there instead (reported as blocked, with how far it stayed from the target)."""
        profile = quintic_transfer(filt.c, filt.v, filt.a, np.clip(target, limits.lower, limits.upper), dt, cap, limits)
        for waypoint in profile if profile is not None else ():
            c, r = filt.step(waypoint)
            rows.append(c)
            masks.append(r)
            phases.append(phase)
            clip_t.append(np.nan)
            if r.any():  # a rule stepped in (a brake for a hand): finish with the filter's own transfer
                break
        # Long enough for the slowest joint at the capped speed, with time to speed up and brake.
        need = np.abs(target - filt.c) / cap + 2 * cap / limits.amax + np.abs(filt.v) / limits.amax
        for _ in range(int(2 * (float(need.max()) + 1.0) / dt)):
            if filt.at_rest_on(target):
                return
            c, r = filt.step(target, cap)
            rows.append(c)
            masks.append(r)
            phases.append(phase)
            clip_t.append(np.nan)
            if r.any() and np.all(r & SELF_COLLISION) and filt.at_rest_on(c):
                blocked[PHASES[phase]] = float(np.abs(target - c).max())
                return
        if not filt.at_rest_on(target, tol=1e-3):
            raise SafetyError(f"could not reach the {PHASES[phase]} target (the transfer did not converge)")

    transfer(scaled[0], 0)
    approach_n = len(rows)
    for k, target in enumerate(scaled):
        c, r = filt.step(target)
        r[scaled_clamped[k]] |= POSITION
        rows.append(c)
        masks.append(r)
        phases.append(1)
        clip_t.append(k * dt / scale)
    if config.return_home:
        transfer(home, 2)
    positions = np.array(rows).reshape(-1, len(names))
    rules = np.array(masks, dtype=np.int64).reshape(-1, len(names))
    counts = {name: int(np.count_nonzero(rules & bit)) for bit, name in RULES.items()}
    report = {
        "time_scale": float(scale),
        "time_scale_needed": needed,
        "time_scale_capped": bool(max(needed["velocity"], needed["acceleration"]) > config.max_time_scale),
        "samples": len(positions),
        "sample_rate_hz": float(fps),
        "approach_s": approach_n * dt,
        "clip_s": len(scaled) * dt,
        "home_s": (len(positions) - approach_n - len(scaled)) * dt,
        "interventions": counts,  # (sample, joint) values each rule changed
        "jerk_limit_exceeded": filt.jerk_exceeded,  # joint-samples, where a rule changed the planned stream
        **jerk_report,
        "self_collision_samples": filt.collision_fallbacks,
        "blocked_by_self_collision_deg": blocked,  # phase -> largest joint distance left to its target
        "min_clearance_m": float(filt.min_clearance) if np.isfinite(filt.min_clearance) else None,
        "collision_checks": filt.collision_checks,
    }
    return Stream(tuple(names), dt, positions, rules, np.array(phases), np.array(clip_t), report)


def violations(
    positions: np.ndarray, dt: float, limits: JointLimits, start_deg: np.ndarray | None = None, tol: float = 1e-6
) -> dict[str, int]:
    """Independent check of a stream: samples outside the limits or over a rate limit (counts, 0 = safe).
    `start_deg`: the pose (at rest) the stream starts from, so the first sample's rates count too."""
    p = np.asarray(positions, float)
    outside = int(np.count_nonzero((p < limits.lower - tol) | (p > limits.upper + tol)))
    if start_deg is not None:
        p = np.vstack([start_deg, start_deg, p])  # at rest before the first sample
    out = {
        "position": outside,
        "velocity": 0,
        "acceleration": 0,
    }
    if len(p) > 1:
        v = np.diff(p, axis=0) / dt
        out["velocity"] = int(np.count_nonzero(np.abs(v) > limits.vmax * (1 + 1e-9) + tol / dt))
    if len(p) > 2:
        a = np.diff(p, 2, axis=0) / dt**2
        out["acceleration"] = int(np.count_nonzero(np.abs(a) > limits.amax * (1 + 1e-9) + 2 * tol / dt**2))
    return out
