#!/usr/bin/env python3
"""A Detour hardware driver in Python: plays the robot for a running ``detourd``.

This is the template for a real robot's driver process. It does what the hardware side of the
contract in ``docs/interface.md`` asks for:

* publish the six IR readings (``ir``) and the pose (``pose``) at 100 Hz, with sequence numbers
  from 1 and ``CLOCK_MONOTONIC`` timestamps taken when the value was produced;
* publish the goal (``goal``) at start, and keep it available for a daemon that attaches later;
* drain ``wheel_cmd`` every tick and apply the newest command (a repeated ``seq`` is ignored);
* stop the wheels when no new command arrived for 100 ms (the daemon may die silently).

Here the "hardware" is a small kinematic model of the 3-wheeled omnidirectional robot, written
from the equations and independent of the Rust simulator: the 3WD forward kinematics with the
default geometry, a first-order motor lag and the wheel-speed limit, integrated at 200 Hz in
real time. There are no obstacles, so every IR sensor reads 76 (the far-range value of
Table 4.2). To drive a real robot, replace :class:`RobotModel` with your motor and sensor I/O:
``apply()`` sends the wheel speeds, ``read_ir()`` reads the ADC, ``pose`` comes from odometry.

The run ends when the robot has been still inside ±1 cm of the goal for 0.5 s ("reached",
exit 0), after ``--timeout`` seconds ("timeout", exit 4), on SIGINT/SIGTERM ("interrupted",
exit 130), or with exit 69 when no daemon answers on the namespace within 10 s.

Usage::

    detourd --namespace lab                          # terminal 1
    python examples/python/driver.py --namespace lab # terminal 2
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import math
import signal
import sys
import time
from dataclasses import dataclass, field
from typing import Sequence

from detour_messages import (
    Channel,
    DetourIpcError,
    Goal,
    IrSample,
    IR_SENSOR_COUNT,
    Mode,
    PoseSample,
    WheelCommand,
    ipc_root_and_prefix,
    open_node,
    validate_namespace,
)

log = logging.getLogger("detour-py-driver")

# --- Timing -----------------------------------------------------------------------------------
PHYSICS_HZ = 200.0  # model integration and command polling rate
PUBLISH_HZ = 100.0  # IR and pose rate (≥ 2× the daemon's 50 ms input timeouts' rate)
GOAL_REPUBLISH_S = 1.0  # the goal is sent again this often, with a new seq
COMMAND_TIMEOUT_S = 0.100  # stop the wheels when no new command arrived for this long
COMMAND_POLL_S = 0.0002  # right after publishing, look for the answer this often
ATTACH_TIMEOUT_S = 10.0  # give up when no daemon has commanded anything by then
LATENCY_SETTLE_S = 2.0  # the reported latencies start this long after the first command

# --- End of run -------------------------------------------------------------------------------
GOAL_BOX_M = 0.01  # |x − x_g| and |y − y_g| within this
SETTLED_SPEED_M_S = 0.002  # still: linear speed below this …
SETTLED_TURN_RAD_S = 0.02  # … and turn rate below this …
SETTLE_S = 0.5  # … for this long

# --- IR ---------------------------------------------------------------------------------------
IR_FAR_RAW = 76  # V_raw of a sensor that sees nothing within 0.40 m (Table 4.2)

# --- Exit codes (those of detour-sim) ---------------------------------------------------------
EXIT_REACHED = 0
EXIT_TIMEOUT = 4
EXIT_NO_DAEMON = 69
EXIT_SOFTWARE = 70
EXIT_INTERRUPTED = 130


# =============================================================================================
# The robot: kinematics, motors, integration
# =============================================================================================


@dataclass(frozen=True)
class RobotGeometry:
    """The default robot of ``detourd`` (``[robot]`` in its config)."""

    wheel_radius_m: float = 0.024  # r
    wheel_distance_m: float = 0.09  # L, from the robot's centre to each wheel
    wheel_angles_rad: tuple[float, float, float] = (math.pi / 3, math.pi, 5 * math.pi / 3)  # a_i
    max_wheel_speed_rad_s: float = 15.0
    motor_time_constant_s: float = 0.03  # τ of the first-order motor lag


def _invert_3x3(m: Sequence[Sequence[float]]) -> list[list[float]]:
    """Inverse of a 3×3 matrix by the adjugate: inv(M) = adj(M) / det(M)."""
    (a, b, c), (d, e, f), (g, h, i) = m
    cofactors = [
        [e * i - f * h, -(d * i - f * g), d * h - e * g],
        [-(b * i - c * h), a * i - c * g, -(a * h - b * g)],
        [b * f - c * e, -(a * f - c * d), a * e - b * d],
    ]
    det = a * cofactors[0][0] + b * cofactors[0][1] + c * cofactors[0][2]
    if abs(det) < 1e-12:
        raise ValueError("singular wheel arrangement: the robot cannot move in every direction")
    # adj(M) is the transpose of the cofactor matrix.
    return [[cofactors[col][row] / det for col in range(3)] for row in range(3)]


class Kinematics:
    """3WD omnidirectional kinematics.

    Inverse kinematics (world velocity → wheel speeds), for wheel i at angle a_i::

        φ̇_i = (1/r) · (−sin(θ + a_i)·ẋ + cos(θ + a_i)·ẏ + L·θ̇)

    i.e. φ̇ = J(θ)·q̇ with J(θ) = J₀·R(θ)ᵀ, where J₀ = J(0) and R(θ) is the planar rotation
    (extended by 1 for θ̇). Forward kinematics therefore needs only the constant inverse J₀⁻¹:
    q̇ = R(θ)·J₀⁻¹·φ̇ — the body-frame velocity J₀⁻¹·φ̇ rotated into the base frame.

    >>> k = Kinematics(RobotGeometry())
    >>> w = k.inverse(0.1, -0.05, 0.3, theta=0.7)
    >>> [round(v, 12) for v in k.forward(w, theta=0.7)]
    [0.1, -0.05, 0.3]
    """

    def __init__(self, geometry: RobotGeometry) -> None:
        r, l = geometry.wheel_radius_m, geometry.wheel_distance_m
        self._j0 = [[-math.sin(a) / r, math.cos(a) / r, l / r] for a in geometry.wheel_angles_rad]
        self._j0_inv = _invert_3x3(self._j0)

    def inverse(self, x_dot: float, y_dot: float, theta_dot: float, theta: float) -> list[float]:
        """Wheel speeds (rad/s) for a base-frame velocity (m/s, m/s, rad/s) at heading θ."""
        c, s = math.cos(theta), math.sin(theta)
        body = (c * x_dot + s * y_dot, -s * x_dot + c * y_dot, theta_dot)  # R(θ)ᵀ·q̇
        return [sum(j * q for j, q in zip(row, body)) for row in self._j0]

    def forward(self, wheels: Sequence[float], theta: float) -> tuple[float, float, float]:
        """Base-frame velocity (ẋ, ẏ, θ̇) for wheel speeds φ̇ (rad/s) at heading θ."""
        u, v, w = (sum(j * p for j, p in zip(row, wheels)) for row in self._j0_inv)  # body frame
        c, s = math.cos(theta), math.sin(theta)
        return (c * u - s * v, s * u + c * v, w)


def wrap_angle(angle: float) -> float:
    """The angle in (−π, π]."""
    wrapped = math.remainder(angle, math.tau)
    return math.pi if wrapped == -math.pi else wrapped


@dataclass
class RobotModel:
    """The simulated robot: true pose and actual wheel speeds, advanced in fixed steps.

    Commanded wheel speeds are clamped to the motor limit and reached through a first-order
    lag, integrated exactly (exponential approach); the pose is integrated with the midpoint
    heading, which is second-order accurate for the turning robot.
    """

    geometry: RobotGeometry
    x: float = 0.0
    y: float = 0.0
    theta: float = 0.0
    wheels: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    commanded: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])

    def __post_init__(self) -> None:
        self.kinematics = Kinematics(self.geometry)

    def apply(self, wheel_rad_s: Sequence[float]) -> None:
        """Sets the wheel speeds the motors should follow (clamped to the limit)."""
        limit = self.geometry.max_wheel_speed_rad_s
        self.commanded = [min(max(w, -limit), limit) for w in wheel_rad_s]

    def step(self, dt: float) -> None:
        """Advances the model by ``dt`` seconds."""
        blend = 1.0 - math.exp(-dt / self.geometry.motor_time_constant_s)
        self.wheels = [w + (c - w) * blend for w, c in zip(self.wheels, self.commanded)]
        _, _, turn = self.kinematics.forward(self.wheels, self.theta)
        x_dot, y_dot, theta_dot = self.kinematics.forward(self.wheels, self.theta + 0.5 * turn * dt)
        self.x += x_dot * dt
        self.y += y_dot * dt
        self.theta = wrap_angle(self.theta + theta_dot * dt)

    def speed(self) -> tuple[float, float]:
        """Linear speed (m/s) and absolute turn rate (rad/s) of the body."""
        x_dot, y_dot, theta_dot = self.kinematics.forward(self.wheels, self.theta)
        return math.hypot(x_dot, y_dot), abs(theta_dot)

    def read_ir(self) -> tuple[int, ...]:
        """Raw readings of S_0 … S_5: nothing in range in this obstacle-free world."""
        return (IR_FAR_RAW,) * IR_SENSOR_COUNT


# =============================================================================================
# The driver: the IPC side
# =============================================================================================


class NoDaemonError(RuntimeError):
    """No ``detourd`` commanded the robot within the attach timeout."""


class StopRequest:
    """A signal handler that only records the request; the loop polls it every tick.

    Doing no more than that in the handler keeps the loop's state consistent: the run ends
    between two ticks and is reported like any other outcome.
    """

    def __init__(self) -> None:
        self.signal_name: str | None = None

    def __call__(self, signum: int, _frame: object) -> None:
        self.signal_name = signal.Signals(signum).name

    def __bool__(self) -> bool:
        return self.signal_name is not None

    def install(self) -> "StopRequest":
        """Handles SIGINT and SIGTERM from now on."""
        signal.signal(signal.SIGINT, self)
        signal.signal(signal.SIGTERM, self)
        return self


@dataclass
class Report:
    """The outcome of a run, printed as JSON with ``--json``.

    ``time_s`` counts from the daemon's first command. ``latency_*_ms`` is the IR-to-actuator
    latency: when this driver picked up the first command computed from an IR sample minus
    the sample's ``ir_timestamp_ns`` (so it includes this driver's polling: every 200 µs after
    a sample, 5 ms otherwise), over the samples from ``LATENCY_SETTLE_S`` after the first
    command on. Before that the daemon is still verifying this driver's rate (32 samples)
    and running free, so a sample waits up to a period: ``startup_latency_max_ms``.
    """

    outcome: str
    final_x: float
    final_y: float
    final_theta: float
    final_error_m: float
    time_s: float
    goal_x: float
    goal_y: float
    commands: int
    watchdog_stops: int
    latency_p50_ms: float | None
    latency_p90_ms: float | None
    latency_p99_ms: float | None
    latency_max_ms: float | None
    startup_latency_max_ms: float | None


@dataclass
class _CommandState:
    """What the driver knows about the daemon's commands."""

    first_rx_ns: int | None = None  # the run's clock starts with the first command
    last_rx_ns: int = 0
    last_seq: int = 0
    last_ir_seq: int = 0  # a later command from the same sample is not a new latency
    mode: Mode | None = None
    received: int = 0
    watchdog_tripped: bool = False
    watchdog_stops: int = 0
    latencies_ns: list[int] = field(default_factory=list)  # from LATENCY_SETTLE_S on
    startup_latency_max_ns: int | None = None  # the worst before


class Driver:
    """Connects a :class:`RobotModel` to ``detourd`` on one namespace."""

    def __init__(self, namespace: str, robot: RobotModel, goal: tuple[float, float]) -> None:
        self.namespace = namespace
        self.robot = robot
        self.goal = goal
        self.goal_set_ns: int | None = None
        self.link = open_node(namespace, "detour-py-driver")
        self.ir = self.link.publisher(Channel.IR)
        self.pose = self.link.publisher(Channel.POSE)
        self.goals = self.link.publisher(Channel.GOAL)
        # Notified after each send: the daemon sleeps until the sample instead of polling.
        self.ir_ready = self.link.notifier(Channel.IR)
        self.goal_ready = self.link.notifier(Channel.GOAL)
        self.commands = self.link.subscriber(Channel.WHEEL_CMD)
        self.seq = {"ir": 0, "pose": 0, "goal": 0}
        self.cmd = _CommandState()

    # --- publishing ---------------------------------------------------------------------------

    def _next_seq(self, stream: str) -> int:
        self.seq[stream] += 1
        return self.seq[stream]

    def publish_sensors(self) -> None:
        """Sends one IR sample and one pose sample, each stamped when it was produced."""
        r = self.robot
        raw = r.read_ir()  # on hardware: read the ADC, then take the timestamp
        self.ir.send(IrSample(seq=self._next_seq("ir"), timestamp_ns=time.monotonic_ns(), raw=raw))
        self.ir_ready.notify()
        seq = self._next_seq("pose")
        self.pose.send(
            PoseSample(seq=seq, timestamp_ns=time.monotonic_ns(), x=r.x, y=r.y, theta=r.theta)
        )

    def publish_goal(self) -> None:
        """Sends the goal with a new seq but the timestamp of when it was set: the daemon keeps
        the goal with the newest timestamp, so a resend never overrides a newer goal (say, an
        operator's ``detourctl goal``)."""
        x, y = self.goal
        seq = self._next_seq("goal")
        if self.goal_set_ns is None:
            self.goal_set_ns = time.monotonic_ns()
        self.goals.send(Goal(seq=seq, timestamp_ns=self.goal_set_ns, x=x, y=y))
        self.goal_ready.notify()

    # --- commands -----------------------------------------------------------------------------

    def poll_commands(self, now_ns: int) -> None:
        """Applies the newest wheel command, if it is new; trips the watchdog when none came."""
        cmd = self.cmd
        command: WheelCommand | None = self.commands.latest()  # drains; older ones are superseded
        if command is not None and command.seq != cmd.last_seq:
            cmd.last_seq, cmd.last_rx_ns = command.seq, now_ns
            cmd.received += 1
            if cmd.first_rx_ns is None:
                cmd.first_rx_ns = now_ns
                log.info("detourd is commanding (namespace %r)", self.namespace)
            mode = Mode.from_wire(command.mode)
            if mode != cmd.mode:
                label = mode.label if mode is not None else f"unknown ({command.mode})"
                log.info("daemon mode: %s", label)
                cmd.mode = mode
            if command.ir_seq > 0 and command.ir_seq != cmd.last_ir_seq:
                cmd.last_ir_seq = command.ir_seq
                latency_ns = now_ns - command.ir_timestamp_ns
                if now_ns - cmd.first_rx_ns < LATENCY_SETTLE_S * 1e9:
                    cmd.startup_latency_max_ns = max(cmd.startup_latency_max_ns or 0, latency_ns)
                else:
                    cmd.latencies_ns.append(latency_ns)
            wheels = list(command.wheel_rad_s)
            valid = mode is not None and all(map(math.isfinite, wheels))
            self.robot.apply(wheels if valid else [0.0, 0.0, 0.0])
            if cmd.watchdog_tripped:
                log.info("wheel commands are back")
                cmd.watchdog_tripped = False
        elif cmd.first_rx_ns is not None and not cmd.watchdog_tripped:
            if now_ns - cmd.last_rx_ns >= COMMAND_TIMEOUT_S * 1e9:
                # The daemon may have been killed without a chance to send a final zero.
                self.robot.apply([0.0, 0.0, 0.0])
                cmd.watchdog_tripped = True
                cmd.watchdog_stops += 1
                log.warning("no new wheel command for %.0f ms: wheels stopped",
                            COMMAND_TIMEOUT_S * 1e3)

    def wait_until(self, release_ns: int, poll: bool) -> None:
        """Sleeps until ``release_ns``; with ``poll``, wakes every ``COMMAND_POLL_S`` to apply a
        new command the moment it arrives (iceoryx2's Python subscriber has no wake-up of its
        own, and the daemon answers within about 100 µs of a sample)."""
        while (now_ns := time.monotonic_ns()) < release_ns:
            remaining_s = (release_ns - now_ns) / 1e9
            time.sleep(min(remaining_s, COMMAND_POLL_S) if poll else remaining_s)
            if poll:
                self.poll_commands(time.monotonic_ns())

    # --- the loop -----------------------------------------------------------------------------

    def run(self, timeout_s: float, stop: StopRequest) -> Report:
        """Plays the robot in real time until the outcome; see the module docstring.

        Every 5 ms tick: take the newest command, let the model catch up with the wall clock in
        fixed 5 ms steps (so the robot keeps moving in real time even when this process is
        late, as a real one would), check for the end of the run, and every other tick publish
        IR and pose.
        """
        robot, (gx, gy), cmd = self.robot, self.goal, self.cmd
        dt_ns = round(1e9 / PHYSICS_HZ)
        dt = dt_ns / 1e9
        publish_every = max(1, round(PHYSICS_HZ / PUBLISH_HZ))

        start_ns = time.monotonic_ns()
        self.publish_goal()
        last_goal_ns = model_ns = release_ns = start_ns
        settled_s = 0.0

        tick = -1  # releases since the start, the one being waited for included
        while True:
            if stop:
                log.info("%s: stopping", stop.signal_name)
                return self._report("interrupted")

            # Sleep until the next release; when late, skip the missed releases but keep their
            # phase: the daemon expects each sample at the phase it learnt, and a new phase
            # would cost the next samples a recheck each (wake-on-sample takes a new phase
            # after 4) or, with "sensor", a period each while the releases slew to it. Right
            # after publishing, the daemon's answer is due: take it as soon as it arrives.
            release_ns += dt_ns
            tick += 1
            now_ns = time.monotonic_ns()
            if release_ns > now_ns:
                self.wait_until(release_ns, poll=tick > 0 and (tick - 1) % publish_every == 0)
            else:
                skipped = (now_ns - release_ns) // dt_ns
                release_ns += skipped * dt_ns
                tick += skipped
            now_ns = time.monotonic_ns()

            self.poll_commands(now_ns)
            if cmd.first_rx_ns is None and now_ns - start_ns > ATTACH_TIMEOUT_S * 1e9:
                raise NoDaemonError(self.namespace)

            while model_ns + dt_ns <= now_ns:
                robot.step(dt)
                model_ns += dt_ns
                speed, turn = robot.speed()
                in_box = abs(robot.x - gx) <= GOAL_BOX_M and abs(robot.y - gy) <= GOAL_BOX_M
                still = speed < SETTLED_SPEED_M_S and turn < SETTLED_TURN_RAD_S
                commanded = cmd.first_rx_ns is not None
                settled_s = settled_s + dt if commanded and in_box and still else 0.0
            if settled_s >= SETTLE_S:
                return self._report("reached")
            if cmd.first_rx_ns is not None and now_ns - cmd.first_rx_ns >= timeout_s * 1e9:
                return self._report("timeout")

            if tick % publish_every == 0:
                self.publish_sensors()
                # A newly attached subscriber (a daemon started after us) gets the goal from the
                # service's history at once …
                self.goals.update_connections()
                # … and it is resent now and then all the same, with a new seq (same timestamp).
                if now_ns - last_goal_ns >= GOAL_REPUBLISH_S * 1e9:
                    self.publish_goal()
                    last_goal_ns = now_ns
        raise AssertionError("unreachable")

    def _report(self, outcome: str) -> Report:
        r, (gx, gy), cmd = self.robot, self.goal, self.cmd
        elapsed_ns = 0 if cmd.first_rx_ns is None else time.monotonic_ns() - cmd.first_rx_ns
        latencies = sorted(cmd.latencies_ns)

        def quantile_ms(q: float) -> float | None:
            return latencies[min(len(latencies) - 1, int(q * len(latencies)))] / 1e6 if latencies else None

        return Report(
            outcome=outcome,
            final_x=r.x,
            final_y=r.y,
            final_theta=r.theta,
            final_error_m=math.hypot(r.x - gx, r.y - gy),
            time_s=elapsed_ns / 1e9,
            goal_x=gx,
            goal_y=gy,
            commands=cmd.received,
            watchdog_stops=cmd.watchdog_stops,
            latency_p50_ms=quantile_ms(0.5),
            latency_p90_ms=quantile_ms(0.9),
            latency_p99_ms=quantile_ms(0.99),
            latency_max_ms=latencies[-1] / 1e6 if latencies else None,
            startup_latency_max_ms=(
                cmd.startup_latency_max_ns / 1e6 if cmd.startup_latency_max_ns is not None else None
            ),
        )


# =============================================================================================
# Command line
# =============================================================================================

EXIT_CODES = {"reached": EXIT_REACHED, "timeout": EXIT_TIMEOUT, "interrupted": EXIT_INTERRUPTED}


def _namespace(value: str) -> str:
    try:
        return validate_namespace(value)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from e


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        description="Python hardware driver for detourd: plays a 3WD robot model over iceoryx2.",
        epilog="Root path and shared-memory prefix: DETOUR_IPC_ROOT "
        "(default /run/detour/ if it is yours, else /tmp/detour-<uid>/) "
        "and DETOUR_IPC_PREFIX (default detour<uid>_), as for detourd. Exit codes: 0 reached, "
        "4 timeout, 69 no daemon, 70 IPC error, 130 interrupted.",
    )
    add = parser.add_argument
    add("--namespace", "-n", type=_namespace, default="default",
        help="robot namespace: the channels are detour/<NAMESPACE>/... (default: %(default)s)")
    add("--goal", nargs=2, type=float, metavar=("X", "Y"), default=[0.7, 1.0],
        help="goal in the base frame, m (default: 0.7 1.0)")
    add("--start", nargs=3, type=float, metavar=("X", "Y", "THETA"), default=[0.0, 0.0, 0.0],
        help="start pose, m, m, rad (default: 0 0 0)")
    add("--timeout", type=float, default=60.0,
        help="give up this many seconds after the first command (default: %(default)s)")
    add("--json", action="store_true",
        help="print the result as one JSON object on the last line of stdout")
    add("--verbose", "-v", action="store_true", help="debug logging")
    args = parser.parse_args(argv)
    if not all(map(math.isfinite, [*args.goal, *args.start])) or not args.timeout > 0:
        parser.error("--goal and --start must be finite and --timeout positive")
    return args


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
    )
    stop = StopRequest().install()
    (x, y, theta), (gx, gy) = args.start, args.goal
    root, prefix = ipc_root_and_prefix()
    robot = RobotModel(RobotGeometry(), x=x, y=y, theta=wrap_angle(theta))
    try:
        driver = Driver(args.namespace, robot, (gx, gy))
    except DetourIpcError as e:
        print(f"driver: {e}", file=sys.stderr)
        return EXIT_SOFTWARE

    log.info("namespace %r (root %s, prefix %s): start (%.3f, %.3f, %.3f), goal (%.3f, %.3f)",
             args.namespace, root, prefix, x, y, theta, gx, gy)
    try:
        report = driver.run(args.timeout, stop)
    except NoDaemonError:
        print(f"driver: no detourd answered on namespace {args.namespace!r} within "
              f"{ATTACH_TIMEOUT_S:.0f} s; start one with `detourd --namespace {args.namespace}` "
              f"(same DETOUR_IPC_ROOT / DETOUR_IPC_PREFIX: {root}, {prefix})", file=sys.stderr)
        return EXIT_NO_DAEMON
    except DetourIpcError as e:
        print(f"driver: {e}", file=sys.stderr)
        return EXIT_SOFTWARE

    if args.json:
        print(json.dumps(dataclasses.asdict(report)))
    else:
        print(f"{report.outcome} at ({report.final_x:.4f}, {report.final_y:.4f}, "
              f"{report.final_theta:.3f}), {report.final_error_m * 1e3:.1f} mm from the goal "
              f"after {report.time_s:.1f} s")
    return EXIT_CODES[report.outcome]


if __name__ == "__main__":
    sys.exit(main())
