"""The Detour IPC contract (version 1) in Python: payloads, channels, QoS and how to attach.

This module mirrors ``shared/interface/src/messages.rs`` and ``shared/interface/src/ipc.rs``; ``docs/interface.md``
documents every field. Each payload is a :class:`ctypes.Structure` whose layout equals the Rust
``#[repr(C)]`` struct byte for byte (natural alignment 8, no implicit padding), and whose
``type_name()`` equals the Rust ``#[type_name(...)]``, so iceoryx2 lets both sides open the same
service. A mismatch in name, size or alignment makes iceoryx2 refuse the service
(``IncompatibleTypes``) instead of letting one side misread the other's bytes.

Attaching::

    import time
    from detour_messages import Channel, IrSample, open_node

    link = open_node("lab")                       # same root path / prefix rule as detourd
    ir = link.publisher(Channel.IR)
    commands = link.subscriber(Channel.WHEEL_CMD)
    ir.send(IrSample(seq=1, timestamp_ns=time.monotonic_ns(), raw=(76,) * 6))
    for command in commands.drain():              # copies, oldest first
        ...

Run as a script with ``--layout`` to print every struct's size, alignment and field offsets as
one JSON object (a Rust test compares it with the Rust layout)::

    python detour_messages.py --layout
"""

from __future__ import annotations

import ctypes
import dataclasses
import enum
import json
import os
import re
import stat
import sys
from typing import Iterator, Type

# ---------------------------------------------------------------------------------------------
# Payloads
# ---------------------------------------------------------------------------------------------

IR_SENSOR_COUNT = 6
"""Number of IR sensors S_0 … S_5 (Table 4.1 order)."""

IR_RAW_MAX = 4095
"""Largest valid raw reading (12-bit ADC); the daemon rejects a sample with a larger one."""

WHEEL_COUNT = 3


class _Payload(ctypes.Structure):
    """Base of every Detour payload: carries the iceoryx2 type name.

    The iceoryx2 Python package (``iceoryx2.get_type_name``) uses a ``type_name()`` method of the
    payload class when there is one, and the class's ``__name__`` otherwise. Subclasses set
    ``_type_name_`` to the exact string of the Rust ``#[type_name("...")]`` attribute.
    """

    _type_name_: str = ""

    @classmethod
    def type_name(cls) -> str:
        """The iceoryx2 type name, identical to the Rust side's."""
        return cls._type_name_

    def as_dict(self) -> dict:
        """The fields as plain Python values (arrays become lists, nested structs dicts)."""
        out = {}
        for name, _ in self._fields_:
            value = getattr(self, name)
            if isinstance(value, ctypes.Array):
                value = list(value)
            elif isinstance(value, _Payload):
                value = value.as_dict()
            out[name] = value
        return out

    def __repr__(self) -> str:
        fields = ", ".join(f"{k}={v!r}" for k, v in self.as_dict().items())
        return f"{type(self).__name__}({fields})"


class IrSample(_Payload):
    """Six raw IR readings, published by the driver (32 bytes)."""

    _type_name_ = "detour::IrSample::v1"
    _fields_ = [
        ("seq", ctypes.c_uint64),
        ("timestamp_ns", ctypes.c_uint64),  # CLOCK_MONOTONIC when the ADC was read
        ("raw", ctypes.c_uint16 * IR_SENSOR_COUNT),  # V_raw of S_0 … S_5, 0..=4095
        ("reserved", ctypes.c_uint32),  # must be zero
    ]


class PoseSample(_Payload):
    """The robot's posture in the base frame F^0, published by the driver (40 bytes)."""

    _type_name_ = "detour::PoseSample::v1"
    _fields_ = [
        ("seq", ctypes.c_uint64),
        ("timestamp_ns", ctypes.c_uint64),  # CLOCK_MONOTONIC when the pose was valid
        ("x", ctypes.c_double),  # m
        ("y", ctypes.c_double),  # m
        ("theta", ctypes.c_double),  # rad, from x_0 to x_R, counter-clockwise
    ]


class Goal(_Payload):
    """A goal position in the base frame; the newest one wins (32 bytes)."""

    _type_name_ = "detour::Goal::v1"
    _fields_ = [
        ("seq", ctypes.c_uint64),
        ("timestamp_ns", ctypes.c_uint64),
        ("x", ctypes.c_double),  # m
        ("y", ctypes.c_double),  # m
    ]


class WheelCommand(_Payload):
    """Wheel angular velocities computed by detourd, with the provenance of its inputs (80 B)."""

    _type_name_ = "detour::WheelCommand::v1"
    _fields_ = [
        ("seq", ctypes.c_uint64),  # one per daemon cycle
        ("timestamp_ns", ctypes.c_uint64),
        ("wheel_rad_s", ctypes.c_double * WHEEL_COUNT),  # φ̇ of wheels 0, 1, 2
        ("ir_seq", ctypes.c_uint64),  # IR sample used (0: none)
        ("ir_timestamp_ns", ctypes.c_uint64),
        ("pose_seq", ctypes.c_uint64),  # pose sample used (0: none)
        ("pose_timestamp_ns", ctypes.c_uint64),
        ("mode", ctypes.c_uint32),  # Mode wire value
        ("reserved", ctypes.c_uint32),
    ]


class DurationStats(_Payload):
    """Summary statistics of a duration, nanoseconds (48 bytes)."""

    _type_name_ = "detour::DurationStats::v1"
    _fields_ = [
        ("min_ns", ctypes.c_uint64),
        ("mean_ns", ctypes.c_uint64),
        ("p50_ns", ctypes.c_uint64),
        ("p99_ns", ctypes.c_uint64),
        ("p999_ns", ctypes.c_uint64),
        ("max_ns", ctypes.c_uint64),
    ]


class DaemonStatus(_Payload):
    """The daemon's state and loop health, published at the status rate (352 bytes).

    Version 2 appends what the strategy is doing (``strategy`` … ``vy_m_s``), version 3 the
    state of the daemon's record (``record_state``, ``record_dropped``), version 4 the sensors
    found dead or stuck in version 3's spare bytes; earlier fields keep their offsets.
    """

    _type_name_ = "detour::DaemonStatus::v4"
    _fields_ = [
        ("seq", ctypes.c_uint64),
        ("timestamp_ns", ctypes.c_uint64),
        ("mode", ctypes.c_uint32),  # Mode of the last cycle
        ("has_goal", ctypes.c_uint32),  # 0/1
        ("goal_x", ctypes.c_double),
        ("goal_y", ctypes.c_double),
        ("target_x", ctypes.c_double),  # active target: goal, or temporary goal while avoiding
        ("target_y", ctypes.c_double),
        ("rho", ctypes.c_double),
        ("alpha", ctypes.c_double),
        ("goal_distance_m", ctypes.c_double),
        ("v", ctypes.c_double),
        ("omega", ctypes.c_double),
        ("min_distance_m", ctypes.c_double),
        ("period_ns", ctypes.c_uint64),
        ("cycles", ctypes.c_uint64),
        ("uptime_ns", ctypes.c_uint64),
        ("missed_releases", ctypes.c_uint64),
        ("deadline_misses", ctypes.c_uint64),
        ("lateness", DurationStats),
        ("execution", DurationStats),
        ("ir_age_ns", ctypes.c_uint64),  # 2**64 - 1: none yet
        ("pose_age_ns", ctypes.c_uint64),
        ("rejected_ir", ctypes.c_uint64),
        ("rejected_pose", ctypes.c_uint64),
        ("rejected_goal", ctypes.c_uint64),
        ("stale_events", ctypes.c_uint64),
        ("strategy", ctypes.c_uint32),  # Strategy wire value
        ("follow_side", ctypes.c_uint32),  # FollowSide wire value (following a boundary)
        ("remembered_points", ctypes.c_uint32),  # (guarded) obstacle points remembered
        ("has_clearance", ctypes.c_uint32),  # 0/1: whether clearance_m holds a value
        ("clearance_m", ctypes.c_double),  # (guarded) safety layer's clearance, metres
        ("speed_scale", ctypes.c_double),  # (guarded) safety layer's speed factor, [0, 1]
        ("vx_m_s", ctypes.c_double),  # commanded translation, robot frame: forward
        ("vy_m_s", ctypes.c_double),  # and to the left, m/s
        ("record_state", ctypes.c_uint32),  # RecordState wire value
        ("dead_sensors", ctypes.c_uint16),  # (guarded) bit i: S_i found dead
        ("stuck_sensors", ctypes.c_uint16),  # (guarded) bit i: S_i found stuck
        ("record_dropped", ctypes.c_uint64),  # record items dropped
    ]


PAYLOADS: tuple[Type[_Payload], ...] = (
    IrSample,
    PoseSample,
    Goal,
    WheelCommand,
    DurationStats,
    DaemonStatus,
)
"""Every payload struct, for layout checks."""

EXPECTED_SIZES = {
    IrSample: 32,
    PoseSample: 40,
    Goal: 32,
    WheelCommand: 80,
    DurationStats: 48,
    DaemonStatus: 352,
}
"""Sizes pinned by ``docs/interface.md``; checked when this module is imported."""

for _struct, _size in EXPECTED_SIZES.items():
    if ctypes.sizeof(_struct) != _size or ctypes.alignment(_struct) != 8:
        raise ImportError(
            f"{_struct.__name__} is {ctypes.sizeof(_struct)} bytes, aligned to "
            f"{ctypes.alignment(_struct)}; the contract says {_size} and 8"
        )


class Mode(enum.IntEnum):
    """What the controller is doing (``WheelCommand.mode``, ``DaemonStatus.mode``)."""

    WAITING = 0  # no goal, or no IR/pose sample yet: wheels zero
    GO_TO_GOAL = 1  # driving to the final goal
    AVOID = 2  # at risk of collision: driving to the temporary goal
    ESCAPE = 3  # no sensor collision-free: turning in place
    GOAL_REACHED = 4  # within controller.goal_tolerance_m: wheels zero
    STALE = 5  # an input is older than its timeout: wheels zero
    INVALID_INPUT = 6  # a sample failed validation: wheels zero
    SHUTDOWN = 7  # the daemon's final command before it exits: wheels zero
    OVERRUN = 8  # deadlines missed monitor.hold_after_misses cycles in a row: wheels zero
    FOLLOW_BOUNDARY = 9  # (guarded) keeping a boundary on one side until closer to the goal
    SCAN = 10  # (guarded) cold start: turning in place to look around before translating
    ARRIVE = 11  # (guarded) near the goal: holonomic position control, heading held

    @property
    def label(self) -> str:
        """The name used in logs and docs, e.g. ``go-to-goal``."""
        return self.name.lower().replace("_", "-")

    @classmethod
    def from_wire(cls, value: int) -> "Mode | None":
        """The mode of a wire value, or None for an unknown one."""
        try:
            return cls(value)
        except ValueError:
            return None


class Strategy(enum.IntEnum):
    """The avoidance strategy the daemon runs (``DaemonStatus.strategy``)."""

    GUARDED = 0  # obstacle memory, boundary following, safety layer (the default)
    HANDOUT = 1  # the lab handout's Section 4.1, unchanged

    @property
    def label(self) -> str:
        """The name used in the configuration and status output, e.g. ``guarded``."""
        return self.name.lower()

    @classmethod
    def from_wire(cls, value: int) -> "Strategy | None":
        """The strategy of a wire value, or None for an unknown one."""
        try:
            return cls(value)
        except ValueError:
            return None


class FollowSide(enum.IntEnum):
    """The side of the boundary being followed (``DaemonStatus.follow_side``)."""

    NONE = 0  # not following a boundary
    LEFT = 1  # the boundary is on the robot's left
    RIGHT = 2  # the boundary is on the robot's right


class RecordState(enum.IntEnum):
    """The state of the daemon's record (``DaemonStatus.record_state``)."""

    OFF = 0  # [record] enabled = false
    ON = 1  # recording
    STOPPED = 2  # recording stopped (disk full or failing: see the daemon's log); the loop runs on


# ---------------------------------------------------------------------------------------------
# Channels and QoS
# ---------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Qos:
    """The publish-subscribe settings every peer must open a service with."""

    max_publishers: int
    max_subscribers: int
    history_size: int
    subscriber_max_buffer_size: int
    enable_safe_overflow: bool = True


_DRIVER_QOS = Qos(max_publishers=4, max_subscribers=8, history_size=1, subscriber_max_buffer_size=4)
_DAEMON_QOS = Qos(max_publishers=1, max_subscribers=8, history_size=1, subscriber_max_buffer_size=4)


class Channel(enum.Enum):
    """The channels of one robot namespace: ``detour/<namespace>/<name>``.

    Driver channels admit a few publishers (a driver hand-over, a test injector); the daemon's
    channels (``wheel_cmd``, ``status``) admit exactly one, which makes the daemon that holds
    them the owner of the robot.
    """

    IR = ("ir", IrSample, _DRIVER_QOS)
    POSE = ("pose", PoseSample, _DRIVER_QOS)
    GOAL = ("goal", Goal, _DRIVER_QOS)
    WHEEL_CMD = ("wheel_cmd", WheelCommand, _DAEMON_QOS)
    STATUS = ("status", DaemonStatus, _DAEMON_QOS)

    def __init__(self, channel_name: str, payload: Type[_Payload], qos: Qos) -> None:
        self.channel_name = channel_name
        self.payload = payload
        self.qos = qos

    def service_name(self, namespace: str) -> str:
        """The iceoryx2 service name of this channel in ``namespace``."""
        return f"detour/{namespace}/{self.channel_name}"

    def event_service_name(self, namespace: str) -> str:
        """The iceoryx2 event service beside the channel: notify it after each send and the
        daemon wakes for the sample at once instead of finding it at its next look."""
        return f"detour/{namespace}/{self.channel_name}::event::v1"


@dataclasses.dataclass(frozen=True)
class EventQos:
    """The settings every peer must open an event service with."""

    max_notifiers: int
    max_listeners: int


EVENT_QOS = EventQos(max_notifiers=8, max_listeners=2)
"""The same for every channel's event service."""


QOS_TABLE = {c.channel_name: c.qos for c in Channel}
"""Channel name → QoS, the table of ``docs/interface.md``."""

# ---------------------------------------------------------------------------------------------
# Attaching: root path, prefix, node, services
# ---------------------------------------------------------------------------------------------

ROOT_ENV = "DETOUR_IPC_ROOT"
"""Environment variable overriding the iceoryx2 root path (``global.root-path``)."""

PREFIX_ENV = "DETOUR_IPC_PREFIX"
"""Environment variable overriding the shared-memory prefix (``global.prefix``)."""
SERVICE_ROOT = "/run/detour/"
"""The unit's runtime directory: the default root of the user it belongs to."""


def ipc_root_and_prefix() -> tuple[str, str]:
    """Root path and prefix in force: the environment, else the per-user default.

    Same rule as ``IpcConfig::resolved`` in ``shared/interface/src/ipc.rs`` (minus the daemon's own config
    file, which a driver does not read): root ``/run/detour/`` if systemd created it for this user
    (the unit's ``RuntimeDirectory=``), else ``/tmp/detour-<uid>/``; prefix ``detour<uid>_``.
    """
    uid = os.geteuid()
    try:
        service_root = os.lstat(SERVICE_ROOT)
        is_service_root = stat.S_ISDIR(service_root.st_mode) and service_root.st_uid == uid
    except OSError:
        is_service_root = False
    default_root = SERVICE_ROOT if is_service_root else f"/tmp/detour-{uid}/"
    root = os.environ.get(ROOT_ENV) or default_root
    prefix = os.environ.get(PREFIX_ENV) or f"detour{uid}_"
    return root, prefix


_NAMESPACE_RE = re.compile(r"[A-Za-z0-9._-]{1,64}")


def validate_namespace(namespace: str) -> str:
    """Returns ``namespace`` if it is a valid path segment (1–64 ASCII letters, digits, '-',
    '_' or '.', as ``detourd`` requires), else raises ValueError."""
    if not _NAMESPACE_RE.fullmatch(namespace):
        raise ValueError(f"{namespace!r} must be 1–64 ASCII letters, digits, '-', '_' or '.'")
    return namespace


class DetourIpcError(RuntimeError):
    """Attaching to, or talking on, a Detour channel failed."""


class RobotOwnedError(DetourIpcError):
    """A single-publisher channel already has its publisher: another daemon owns the robot."""


def _iox2():
    """The iceoryx2 module, imported on first use so that ``--layout`` needs only ctypes."""
    try:
        import iceoryx2
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise DetourIpcError(
            "the iceoryx2 Python package is missing: pip install iceoryx2==0.10.0"
        ) from e
    return iceoryx2


def make_config(root: str | None = None, prefix: str | None = None):
    """An iceoryx2 ``Config`` with Detour's root path and prefix.

    Starts from ``iceoryx2.config.default()`` (the built-in defaults, like the Rust side's
    ``Config::default()``; ``global_config()`` would also read an ``iceoryx2.toml`` if one is
    installed) and sets ``global_cfg.root_path`` and ``global_cfg.prefix``. The ``global_cfg``
    view shares its storage with the config, so the assignments change the config itself.
    """
    iox2 = _iox2()
    env_root, env_prefix = ipc_root_and_prefix()
    root, prefix = root or env_root, prefix or env_prefix
    config = iox2.config.default()
    try:
        config.global_cfg.root_path = iox2.Path.new(root)
    except Exception as e:
        raise DetourIpcError(f"invalid iceoryx2 root path {root!r}: {e}") from e
    try:
        config.global_cfg.prefix = iox2.FileName.new(prefix)
    except Exception as e:
        raise DetourIpcError(f"invalid iceoryx2 prefix {prefix!r}: {e}") from e
    return config


class _Port:
    """An iceoryx2 port of one channel, released by :meth:`close` or when collected.

    Using an iceoryx2 port after ``delete()`` aborts the whole process (a Rust panic in the
    bindings), so the port is dropped from this object on close and any later use raises.
    """

    def __init__(self, port, channel: Channel, service: str) -> None:
        self._iox2_port = port
        self.channel = channel
        self.service = service

    @property
    def _port(self):
        if self._iox2_port is None:
            raise DetourIpcError(f"the port on {self.service} is closed")
        return self._iox2_port

    def close(self) -> None:
        """Releases the port now instead of when the object is collected."""
        if self._iox2_port is not None:
            self._iox2_port.delete()
            self._iox2_port = None


class Publisher(_Port):
    """The sending end of a channel."""

    def send(self, value: _Payload) -> None:
        """Copies ``value`` into a loaned shared-memory sample and publishes it."""
        if not isinstance(value, self.channel.payload):
            expected = self.channel.payload.__name__
            raise TypeError(f"{self.service} carries {expected}, not {type(value).__name__}")
        try:
            self._port.loan_uninit().write_payload(value).send()
        except DetourIpcError:
            raise
        except Exception as e:
            raise DetourIpcError(f"sending on {self.service} failed: {e!r}") from e

    def update_connections(self) -> None:
        """Connects subscribers that appeared since the last send and hands them the history
        (the last sample, ``history_size`` = 1), so a late subscriber gets e.g. the goal."""
        port = self._port
        try:
            port.update_connections()
        except Exception:  # a transient failure; the next call retries
            pass


class Notifier(_Port):
    """The sending end of a channel's event."""

    def notify(self) -> None:
        """Wakes the daemon for the sample just sent. A failure is ignored: the daemon finds
        the sample at its next look anyway."""
        try:
            self._port.notify()
        except Exception:
            pass


class Subscriber(_Port):
    """The receiving end of a channel."""

    def drain(self) -> Iterator[_Payload]:
        """Yields a copy of every sample received since the last call, oldest first.

        Each payload is copied out of shared memory and its sample released right away, so the
        subscriber never holds more than one borrowed sample.
        """
        payload_type = self.channel.payload
        port = self._port
        while True:
            try:
                sample = port.receive()
            except Exception as e:
                raise DetourIpcError(f"receiving on {self.service} failed: {e!r}") from e
            if sample is None:
                return
            value = payload_type.from_buffer_copy(sample.payload().contents)
            sample.delete()
            yield value

    def latest(self) -> _Payload | None:
        """The newest sample received since the last call (older ones are dropped), or None."""
        newest = None
        for newest in self.drain():
            pass
        return newest


class Link:
    """A process's attachment to one robot namespace: an iceoryx2 node plus the channels."""

    def __init__(self, node, config, namespace: str) -> None:
        self.node = node
        self.config = config
        self.namespace = namespace

    def service(self, channel: Channel):
        """Opens (or creates) the channel's service with the contract's QoS.

        Returns the iceoryx2 ``PortFactoryPublishSubscribe``. Every peer must ask for exactly the
        settings of the QoS table: iceoryx2 refuses a peer asking for more than the service was
        created with, and a peer with another payload layout (type name, size, alignment).
        """
        iox2 = _iox2()
        service = channel.service_name(self.namespace)
        qos = channel.qos
        try:
            return (
                self.node.service_builder(iox2.ServiceName.new(service))
                .publish_subscribe(channel.payload)
                .max_publishers(qos.max_publishers)
                .max_subscribers(qos.max_subscribers)
                .history_size(qos.history_size)
                .subscriber_max_buffer_size(qos.subscriber_max_buffer_size)
                .enable_safe_overflow(qos.enable_safe_overflow)
                .open_or_create()
            )
        except Exception as e:
            raise DetourIpcError(
                f"cannot open channel {service}: {e} (a peer with another Detour version or "
                "other settings may hold it; stop it, or use another --namespace)"
            ) from e

    def publisher(self, channel: Channel) -> Publisher:
        """A publisher on ``channel``; :class:`RobotOwnedError` if its one slot is taken."""
        iox2 = _iox2()
        service = channel.service_name(self.namespace)
        try:
            port = self.service(channel).publisher_builder().create()
        except iox2.PublisherCreateError as e:
            if "ExceedsMaxSupportedPublishers" in str(e):
                slots = channel.qos.max_publishers
                raise RobotOwnedError(f"{service} already has its {slots} publisher(s)") from e
            raise DetourIpcError(f"cannot create a publisher on {service}: {e}") from e
        return Publisher(port, channel, service)

    def notifier(self, channel: Channel) -> Notifier:
        """A notifier of ``channel``'s event, opened with :data:`EVENT_QOS`."""
        iox2 = _iox2()
        service = channel.event_service_name(self.namespace)
        try:
            event = (
                self.node.service_builder(iox2.ServiceName.new(service))
                .event()
                .max_notifiers(EVENT_QOS.max_notifiers)
                .max_listeners(EVENT_QOS.max_listeners)
                .open_or_create()
            )
            port = event.notifier_builder().create()
        except Exception as e:
            raise DetourIpcError(f"cannot create a notifier on {service}: {e}") from e
        return Notifier(port, channel, service)

    def subscriber(self, channel: Channel) -> Subscriber:
        """A subscriber on ``channel``."""
        iox2 = _iox2()
        service = channel.service_name(self.namespace)
        try:
            port = self.service(channel).subscriber_builder().create()
        except iox2.SubscriberCreateError as e:
            raise DetourIpcError(f"cannot create a subscriber on {service}: {e}") from e
        return Subscriber(port, channel, service)


def open_node(
    namespace: str = "default", node_name: str = "detour-py", *, handle_signals: bool = False
) -> Link:
    """Creates an iceoryx2 node for ``namespace`` with Detour's root path and prefix.

    Like the Rust ``Link::attach``, it then removes the resources of dead nodes (e.g. a driver
    killed with SIGKILL) before anything is opened.

    ``handle_signals=False`` (the default) creates the node with ``SignalHandlingMode.Disabled``,
    so iceoryx2 installs no SIGINT/SIGTERM handler of its own and Python's ``signal`` module
    keeps working as usual; pass True to let ``node.wait()`` report termination requests instead.
    """
    iox2 = _iox2()
    validate_namespace(namespace)
    config = make_config()
    root = config.global_cfg.root_path.to_string()
    modes = iox2.SignalHandlingMode
    mode = modes.HandleTerminationRequests if handle_signals else modes.Disabled
    try:
        node = (
            iox2.NodeBuilder.new()
            .name(iox2.NodeName.new(node_name))
            .config(config)
            .signal_handling_mode(mode)
            .create(iox2.ServiceType.Ipc)
        )
    except Exception as e:
        raise DetourIpcError(
            f"cannot create the iceoryx2 node {node_name!r} under {root}: {e} "
            "(is the directory writable?)"
        ) from e
    node.try_cleanup_dead_nodes()
    return Link(node, config, namespace)


# ---------------------------------------------------------------------------------------------
# Layout report
# ---------------------------------------------------------------------------------------------


def layout() -> dict:
    """Struct name → {"size", "align", "fields": {field: offset}} for every payload."""
    return {
        s.__name__: {
            "size": ctypes.sizeof(s),
            "align": ctypes.alignment(s),
            "fields": {name: getattr(s, name).offset for name, _ in s._fields_},
        }
        for s in PAYLOADS
    }


def _main(argv: list[str]) -> int:
    import argparse

    parser = argparse.ArgumentParser(description="The Detour IPC payloads in ctypes.")
    parser.add_argument(
        "--layout", action="store_true", help="print sizes, alignments and field offsets as JSON"
    )
    parser.add_argument(
        "--channels", action="store_true", help="print the channels, type names and QoS as JSON"
    )
    parser.add_argument(
        "--enums", action="store_true", help="print the wire values of Mode, Strategy, FollowSide, RecordState as JSON"
    )
    args = parser.parse_args(argv)
    if args.enums:
        print(json.dumps({e.__name__: {m.name: m.value for m in e} for e in (Mode, Strategy, FollowSide, RecordState)}))
        return 0
    if args.channels:
        table = {
            c.channel_name: {
                "service": c.service_name("<namespace>"),
                "payload": c.payload.__name__,
                "type_name": c.payload.type_name(),
                **dataclasses.asdict(c.qos),
                "event": {"service": c.event_service_name("<namespace>"), **dataclasses.asdict(EVENT_QOS)},
            }
            for c in Channel
        }
        print(json.dumps(table))
    if args.layout or not args.channels:
        print(json.dumps(layout()))
    return 0


if __name__ == "__main__":
    sys.exit(_main(sys.argv[1:]))
