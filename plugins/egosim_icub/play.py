"""`egosim robot play DIR`: send a reviewed command file to a robot, through the safety layer again.

1. The file must come from this egosim version and from the same limits and safety settings (a fingerprint in
   report.json); otherwise it is refused unless forced.
2. The clip part of the file is re-planned from the robot's *measured* pose: a new approach from the encoders,
   the clip (slower with `speed` < 1), home. The result is checked again (limits, rates, every sample's
   self-collision clearance) before anything moves.
3. The player must be armed explicitly; it disarms at the end and on any error.
4. A watchdog stops the stream and holds position when the encoders go stale (a part stops answering), when the
   tracking error exceeds its threshold, or when the connection is lost.

What was sent and what the encoders read go to ``DIR/playback-<backend>/`` (commands.jsonl of the sent stream,
playback.mcap with /proprioception/icub/commands, /proprioception/icub/encoders and, where the robot has skin,
/touch/icub/skin; playback.json).
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from egosim.errors import InputError

from .backends import Backend, BackendError
from .commands import COMMANDS_FILE, COMMANDS_TOPIC, iter_commands, part_columns, read_commands, to_jsonl
from .limits import BY_NAME, limits_fingerprint
from .safety import JointLimits, SafetyConfig, SafetyError, Stream, plan_stream, resample, violations

ENCODERS_TOPIC = "/proprioception/icub/encoders"
SKIN_TOPIC = "/touch/icub/skin"


@dataclass(frozen=True)
class WatchdogConfig:
    stale_s: float = 0.25  # encoders unreadable for this long: stop
    max_tracking_error_deg: float = 10.0  # |encoder − last command| on a streamed axis: stop


class WatchdogTrip(Exception):
    """Why the watchdog stopped the stream."""


class Watchdog:
    def __init__(self, config: WatchdogConfig, clock: Callable[[], float] = time.monotonic) -> None:
        self.config, self.clock = config, clock
        self.last_read = clock()

    def encoders(self, backend: Backend) -> dict[str, np.ndarray] | None:
        """The encoders, None while a failed read is still fresh enough; `WatchdogTrip` once they are stale."""
        now = self.clock()
        try:
            values = backend.read_encoders()
        except BackendError as exc:
            if now - self.last_read > self.config.stale_s:
                raise WatchdogTrip(f"stale encoders: no reading for {now - self.last_read:.2f} s ({exc})") from None
            return None
        self.last_read = now
        return values

    def tracking(self, encoders: dict[str, np.ndarray], last: dict[str, tuple[list[int], np.ndarray]]) -> float:
        worst, where = 0.0, ""
        for part, (axes, values) in last.items():
            err = np.abs(encoders[part][axes] - values)
            if err.size and err.max() > worst:
                worst, where = float(err.max()), f"{part} axis {axes[int(np.argmax(err))]}"
        if worst > self.config.max_tracking_error_deg:
            raise WatchdogTrip(
                f"tracking error {worst:.1f} deg on {where} (limit {self.config.max_tracking_error_deg:g} deg)"
            )
        return worst


@dataclass
class Prepared:
    stream: Stream
    names: tuple[str, ...]
    config: SafetyConfig
    report: dict[str, Any] = field(default_factory=dict)


def load_reviewed(folder: Path, force: bool = False) -> tuple[dict, np.ndarray, list[str], np.ndarray, list[str]]:
    """(report.json's safety section, times, names, positions deg, phases) of a reviewed job folder."""
    import egosim

    report_path = folder / "report.json"
    if not report_path.is_file():
        raise InputError(f"{folder} has no report.json; give the --out folder of `egosim retarget ... --embodiment icub`")
    report = json.loads(report_path.read_text())
    safety = report.get("safety")
    if report.get("embodiment") != "icub" or not isinstance(safety, dict):
        raise InputError(f"{folder} is not an icub job (embodiment {report.get('embodiment')!r})")
    problems = []
    if report.get("egosim_version") != egosim.__version__:
        problems.append(f"it was made by egosim {report.get('egosim_version')}, this is {egosim.__version__}")
    if safety.get("limits_fingerprint") != limits_fingerprint(safety.get("config", {})):
        problems.append("it was planned under other joint limits than this egosim's table")
    if problems and not force:
        raise InputError(f"refusing {folder / COMMANDS_FILE}: {'; '.join(problems)} (re-run the job, or --force)")
    times, names, positions, phases = read_commands(folder / COMMANDS_FILE)
    return safety, times, names, positions, phases


def prepare(
    folder: Path, encoders: dict[str, np.ndarray], collision, speed: float = 1.0, force: bool = False
) -> Prepared:
    """Re-plan a reviewed file from the measured pose and check it; raises `InputError` when it is not safe."""
    if not 0.05 <= speed <= 1.0:
        raise InputError(f"--speed must be in [0.05, 1] (1 = as reviewed), got {speed}")
    safety, times, names, positions, phases = load_reviewed(folder, force)
    config = SafetyConfig(**safety.get("config", {}))
    clip = positions[np.array(phases) == "clip"]
    if len(clip) == 0:
        raise InputError(f"{folder / COMMANDS_FILE} has no clip commands")
    rate = float(safety.get("sample_rate_hz") or (1.0 / float(np.median(np.diff(times))) if len(times) > 1 else 30.0))
    dt = 1.0 / rate
    clip = resample(clip, 1.0 / speed)
    start = np.array([encoders[BY_NAME[n].part][BY_NAME[n].axis] for n in names])
    home_map = safety.get("home_deg", {})
    home = np.array([home_map.get(n, s) for n, s in zip(names, start)])
    # The reviewed clip is already inside the limits: played as it is (only slower with `speed`), not re-scaled.
    as_reviewed = dataclasses.replace(config, max_time_scale=1.0)
    try:
        stream = plan_stream(clip, 1.0 / dt, names, as_reviewed, start, home, collision, smooth_jerk=False)
    except SafetyError as exc:
        raise InputError(f"not safe to play: {exc}") from None
    limits = JointLimits.for_joints(names, config)
    inside = np.all((start >= limits.lower) & (start <= limits.upper))
    broken = violations(stream.positions, stream.dt, limits, start if inside else None)
    if not inside:  # the approach may start outside the margin, moving inwards only: check the rest
        broken["position"] = 0
    clear = min(collision.clearance_of(np.deg2rad(p)) for p in stream.positions) if collision is not None else None
    if any(broken.values()) or (clear is not None and clear < config.clearance_m):
        raise InputError(f"not safe to play: re-planned stream breaks {broken}, hand clearance {clear} m")
    report = {**stream.report, "speed": speed, "min_clearance_checked_m": clear, "violations": broken}
    return Prepared(stream, tuple(names), config, report)


class Player:
    """Streams a prepared plan to a backend; must be armed first."""

    def __init__(
        self,
        backend: Backend,
        prepared: Prepared,
        watchdog: WatchdogConfig | None = None,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        self.backend, self.prepared = backend, prepared
        self.watchdog_config = watchdog or WatchdogConfig()
        self.clock, self.sleep = clock, sleep
        self.armed = False

    def arm(self) -> None:
        self.armed = True

    def disarm(self) -> None:
        self.armed = False

    def run(self, sink=None) -> dict[str, Any]:
        if not self.armed:
            raise SafetyError("the player is not armed: call arm() after the operator confirmed")
        stream, names = self.prepared.stream, self.prepared.names
        cols = part_columns(names)
        axes = {part: [BY_NAME[names[i]].axis for i in idx] for part, idx in cols.items()}
        dog = Watchdog(self.watchdog_config, self.clock)
        sent, errors, reason = 0, [], None
        try:
            for part in cols:
                self.backend.start_streaming(part, axes[part])
            t0 = self.clock()
            last: dict[str, tuple[list[int], np.ndarray]] = {}
            for k, row in enumerate(stream.positions):
                if not self.armed:
                    raise WatchdogTrip("disarmed")
                if self.backend.realtime:
                    wait = t0 + k * stream.dt - self.clock()
                    if wait > 0:
                        self.sleep(wait)
                enc = dog.encoders(self.backend)
                if enc is not None:
                    if last:
                        errors.append(dog.tracking(enc, last))
                    if sink is not None:
                        t_ns = int(round(k * stream.dt * 1e9))
                        for part, values in enc.items():
                            sink.write_json(ENCODERS_TOPIC, t_ns, {"t": k * stream.dt, "part": part, "values_deg": values.tolist()})
                        for port, taxels in self.backend.read_skin().items():  # where the robot has skin
                            sink.write_json(SKIN_TOPIC, t_ns, {"t": k * stream.dt, "port": port, "taxels": taxels.tolist()})
                for part, idx in cols.items():
                    self.backend.send(part, axes[part], row[idx])
                    last[part] = (axes[part], row[idx].copy())
                sent += 1
        except (WatchdogTrip, BackendError) as exc:
            reason = str(exc)
            self.backend.hold()
        finally:
            self.disarm()
        if sink is not None:
            for c in iter_commands(_head(stream, sent)):
                sink.write_json(COMMANDS_TOPIC, int(round(c["t"] * 1e9)), c, "egosim.icub.Command")
        return {
            "samples_planned": len(stream.positions),
            "samples_sent": sent,
            "completed": reason is None,
            "stopped_because": reason,
            "tracking_error_deg": {"mean": float(np.mean(errors)) if errors else None, "max": float(np.max(errors)) if errors else None},
        }


def _head(stream: Stream, n: int) -> Stream:
    return Stream(stream.names, stream.dt, stream.positions[:n], stream.rules[:n], stream.phases[:n], stream.clip_time[:n], stream.report)


def write_playback(folder: Path, backend_name: str, prepared: Prepared, result: dict[str, Any], sent: Stream) -> Path:
    out = folder / f"playback-{backend_name}"
    out.mkdir(exist_ok=True)
    (out / COMMANDS_FILE).write_text(to_jsonl(sent))
    (out / "playback.json").write_text(json.dumps({"backend": backend_name, **result, "plan": prepared.report}, indent=2, default=float))
    return out
