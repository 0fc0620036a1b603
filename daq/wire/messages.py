"""The messages valvebench puts on zenoh, one :class:`~valvebench.daq.wire.cdr.Codec` each.

All quantities are SI (m, m/s, Pa, A, N, s); times are integer nanoseconds. ``stamp_ns`` of a
sample is the *bench* clock (from the bench's own time signal); ``stamp`` of the messages that
have a time of their own (samples, truth, controller states) is the same instant on the wall
clock, as ROS 2's ``builtin_interfaces/Time``: the run's origin (the wall-clock time of bench
time 0, which the daq sets when its bench clock starts) + ``stamp_ns``, so that one clock
serves the run (docs/recorder.md); ``host_ns`` fields are the publishing host's
``time.time_ns()``, used for latency only.
"""

from __future__ import annotations

import enum
from typing import NamedTuple

from .cdr import F64, U8, U16, U64, Bool, Codec, CodecError, Stamp, Str

SCHEMA_PACKAGE = "valvebench_msgs/msg"


class BenchStatus(enum.IntFlag):
    """Status bits of the bench, as sent in the ``BenchHydraulics`` frame."""

    ENABLED = 1  # amplifier output enabled
    FAULT = 2  # bench reports a fault (supply, sensor)
    OVERRANGE = 4  # a sensor is at the end of its range


class BenchSample(NamedTuple):
    """One bench period: LVDT position, pressures and pilot current."""

    seq: U64
    stamp_ns: U64
    stamp: Stamp  # origin + stamp_ns (wall clock)
    host_ns: U64
    position_m: F64
    p_a_pa: F64
    p_b_pa: F64
    pilot_current_a: F64
    alive: U8
    status: U8

    @property
    def p_l_pa(self) -> float:
        """Load pressure p_L = p_A − p_B (Pa)."""
        return self.p_a_pa - self.p_b_pa


class AmplifierCommand(NamedTuple):
    """A pilot-current demand that answers the sample ``sample_seq``."""

    seq: U64
    sample_seq: U64
    host_ns: U64
    current_a: F64
    enable: Bool


class EventKind(enum.IntEnum):
    SERVICE_START = 1
    SERVICE_STOP = 2
    RUN_START = 3
    RUN_STOP = 4
    ARMED = 5
    WATCHDOG_TRIP = 6
    COMMAND_REJECTED = 7
    BAD_FRAME = 8
    BENCH_FAULT = 9
    SAMPLE_GAP = 10
    DEADLINE_MISS = 11


#: the daq status's ``trip_reason`` after a controller released the bench at its run's end (no
#: trip: every other reason while disarmed is a trip or an operator's disarm)
RELEASED = "released by the controller"


class RejectReason(enum.IntEnum):
    """Why the daq refused a command (``BenchEvent.code`` of ``COMMAND_REJECTED``)."""

    MALFORMED = 1
    NON_FINITE = 2
    OUT_OF_RANGE = 3
    STALE = 4
    OUT_OF_SEQUENCE = 5
    FUTURE_SAMPLE = 6
    DISARMED = 7


class BadFrame(enum.IntEnum):
    """What was wrong with a CAN frame (``BenchEvent.code`` of ``BAD_FRAME``)."""

    UNKNOWN_ID = 1
    WRONG_LENGTH = 2
    UNDECODABLE = 3
    INCOMPLETE_CYCLE = 4
    ALIVE_STUCK = 5


class BenchEvent(NamedTuple):
    """Something that happened: watchdog trip, rejected command, bad frame, run start/stop…

    ``count`` is the running total of events of this kind and code since the service started,
    so that a rate-limited event stream still tells how many happened.
    """

    host_ns: U64
    sample_seq: U64
    count: U64  # type: ignore[assignment]  # shadows tuple.count; the name is in the wire schema
    value: F64
    kind: U8
    code: U16
    detail: Str


class SimTruth(NamedTuple):
    """Ground truth of the simulated bench at bench time ``stamp_ns`` (no controller reads it)."""

    stamp_ns: U64
    stamp: Stamp  # origin + stamp_ns (wall clock)
    position_m: F64
    velocity_m_s: F64
    bristle_z_m: F64
    friction_n: F64
    drive_force_n: F64
    fs_pos_n: F64
    fc_pos_n: F64
    fs_neg_n: F64
    fc_neg_n: F64
    vs_pos_m_s: F64
    vs_neg_m_s: F64
    sigma0_n_m: F64
    sigma1_n_s_m: F64
    sigma2_n_s_m: F64


class ControlLaw(enum.IntEnum):
    PID = 1
    FEEDFORWARD = 2  # PID + LuGre feed-forward
    ADAPTIVE = 3  # adaptive LuGre
    IDENTIFY = 4  # the friction identification's PID (its own gains)


class ControllerState(NamedTuple):
    """The controller's view after answering sample ``sample_seq`` (bench time ``stamp_ns``).

    Estimator and observer states follow docs/design.md section 3; fields a law does not have are NaN.
    """

    sample_seq: U64
    stamp_ns: U64
    stamp: Stamp  # the answered sample's
    x_ref_m: F64  # reference x_d
    v_ref_m_s: F64
    x_hat_m: F64  # Kalman estimates
    v_hat_m_s: F64
    v_hat_var: F64  # variance of v̂ ((m/s)²)
    error_m: F64  # measured e = x_m − x_d
    eps_m_s: F64  # ε = ė + λ·e
    z0_hat_m: F64
    z1_hat_m: F64
    sigma0_hat_n_m: F64
    sigma1_hat_n_s_m: F64
    sigma_hat_n_s_m: F64
    friction_hat_n: F64  # friction F̂_f the law adds to u (N), signed as SimTruth.friction_n
    force_n: F64  # force demand u
    current_a: F64  # pilot-current command sent
    compute_us: F64  # wall time of this step (µs)
    law: U8  # ControlLaw


_STAMPED = {"stamp_ns": "bench time (ns from the bench clock's 0)",
            "stamp": "stamp_ns on the wall clock: the run's origin + stamp_ns"}
SAMPLE = Codec(BenchSample, f"{SCHEMA_PACKAGE}/BenchSample", version=2,
               doc={**_STAMPED, "status": "BenchStatus bits"}, enums={"status": BenchStatus})
COMMAND = Codec(AmplifierCommand, f"{SCHEMA_PACKAGE}/AmplifierCommand", version=1)
EVENT = Codec(BenchEvent, f"{SCHEMA_PACKAGE}/BenchEvent", version=1,
              doc={"kind": "EventKind", "code": "RejectReason or BadFrame for those kinds"},
              enums={"kind": EventKind})  # code: its meaning depends on kind, so no constants
TRUTH = Codec(SimTruth, f"{SCHEMA_PACKAGE}/SimTruth", version=2, doc=_STAMPED)
STATE = Codec(ControllerState, f"{SCHEMA_PACKAGE}/ControllerState", version=3,
              doc={**_STAMPED, "stamp": "the answered sample's stamp", "law": "ControlLaw"},
              enums={"law": ControlLaw})
#: Older wire versions the archive readers (and the recorder) still read, newest first; a
#: table of one has the fields it lacks as NaN (``stamp``: its columns as float NaN).
LEGACY: dict[str, tuple[Codec, ...]] = {
    SAMPLE.schema_name: (SAMPLE.without(("stamp",), version=1),),
    TRUTH.schema_name: (TRUTH.without(("stamp",), version=1),),
    STATE.schema_name: (STATE.without(("stamp",), version=2),
                        STATE.without(("stamp", "friction_hat_n"), version=1)),
}


def decode_known(codec: Codec, data: bytes | bytearray | memoryview) -> tuple:
    """``data`` decoded by ``codec`` or, failing that, by the older version of :data:`LEGACY`
    its version byte names; the :class:`~.cdr.CodecError` of ``codec`` if neither fits."""
    try:
        return codec.decode(data)
    except CodecError:
        version = data[4] if len(data) > 4 else None
        for old in LEGACY.get(codec.schema_name, ()):
            if old.version == version:
                return old.decode(data)
        raise
