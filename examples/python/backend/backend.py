"""A rally arm backend in Python, from the contract alone (docs/backend-contract.md).

It takes rallyd's joint commands and publishes joint states at 500 Hz, its "arm"
following each accepted setpoint exactly. It checks every command as the contract says,
reports what it rejected, and when told to hold or when commands stop it brakes the arm
to rest (never a freeze at speed) and holds where it stopped. Run it in a domain with

    RALLY_IOX2_PREFIX=mylab_ python3 examples/python/backend/backend.py [SECONDS]

A plain Python loop is not a real-time one: on a loaded machine it can stall for longer
than rallyd's 20 ms state watchdog (`control.state_timeout`), which rallyd then reports
as a fault. It is here to show the contract, not to drive a robot.
"""

import ctypes
import os
import signal
import sys
import time

import iceoryx2 as iox2

DOF = 7
F64x7 = ctypes.c_double * DOF

# The joint ranges of config/wam7.urdf, rad.
LOWER = [-2.6, -2.0, -2.8, -0.9, -4.76, -1.6, -3.0]
UPPER = [2.6, 2.0, 2.8, 3.1, 1.24, 1.6, 3.0]
# rallyd's rest posture (config/rallyd.toml): where the arm starts.
REST = [1.28, 0.95, -0.03, 2.51, -1.2, 0.98, -0.16]
COMMAND_TIMEOUT_NS = 50_000_000
PERIOD_NS = 2_000_000
# How hard a stop brakes each joint, rad/s² (a constant deceleration: this arm has no
# motors to spare a jerk limit for).
BRAKE = 100.0

# Command modes, status bits and rejection reasons (docs/backend-contract.md).
TRACK, HOLD = 1, 2
TRACKING, HOLDING, COMMAND_TIMEOUT, REJECTED = 1, 2, 4, 8
NONE, NON_FINITE, UNKNOWN_MODE, STALE, OUT_OF_RANGE = 0, 1, 2, 3, 4


class JointCommand(ctypes.Structure):
    """rallyd → backend; the layout of the Rust `#[repr(C)]` struct, field by field."""

    _fields_ = [
        ("sequence", ctypes.c_uint64),
        ("timestamp_ns", ctypes.c_uint64),
        ("mode", ctypes.c_uint32),
        ("has_torque", ctypes.c_uint32),
        ("q", F64x7),
        ("qd", F64x7),
        ("qdd", F64x7),
        ("torque", F64x7),
        ("observation_sequence", ctypes.c_uint64),
        ("published_ns", ctypes.c_uint64),
    ]

    @staticmethod
    def type_name():
        return "rally::v1::JointCommand"


class JointState(ctypes.Structure):
    """backend → rallyd."""

    _fields_ = [
        ("sequence", ctypes.c_uint64),
        ("timestamp_ns", ctypes.c_uint64),
        ("q", F64x7),
        ("qd", F64x7),
        ("torque", F64x7),
        ("status", ctypes.c_uint32),
        ("last_rejection", ctypes.c_uint32),
        ("rejected_commands", ctypes.c_uint64),
        ("command_sequence", ctypes.c_uint64),
    ]

    @staticmethod
    def type_name():
        return "rally::v1::JointState"


def service(node, name, payload, history):
    """A pub-sub service with exactly the settings of the contract's table."""
    return (
        node.service_builder(iox2.ServiceName.new(name))
        .publish_subscribe(payload)
        .max_publishers(1)
        .max_subscribers(16)
        .history_size(history)
        .subscriber_max_buffer_size(64)
        .enable_safe_overflow(True)
        .open_or_create()
    )


def open_node(name):
    """The node, in the domain of RALLY_IOX2_PREFIX; the signals are this program's."""
    config = iox2.config.default()
    prefix = os.environ.get("RALLY_IOX2_PREFIX")
    if prefix:
        config.global_cfg.prefix = iox2.FileName.new(prefix)
    return (
        iox2.NodeBuilder.new()
        .name(iox2.NodeName.new(name))
        .config(config)
        .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
        .create(iox2.ServiceType.Ipc)
    )


def check(command, accepted, now):
    """The contract's checks, in its order: mode, finite, fresh, in range."""
    if command.mode not in (TRACK, HOLD):
        return UNKNOWN_MODE
    values = list(command.q) + list(command.qd) + list(command.qdd) + list(command.torque)
    if any(v != v or v in (float("inf"), float("-inf")) for v in values):
        return NON_FINITE
    if command.sequence <= accepted or command.timestamp_ns + COMMAND_TIMEOUT_NS < now:
        return STALE
    if command.mode == TRACK and any(
        not LOWER[j] <= command.q[j] <= UPPER[j] for j in range(DOF)
    ):
        return OUT_OF_RANGE
    return NONE


def braked(q, qd):
    """One period of a stop: each joint slows by at most BRAKE·period, moving on as it does."""
    dt = PERIOD_NS * 1e-9
    slowed = [v - max(-BRAKE * dt, min(BRAKE * dt, v)) for v in qd]
    return [p + 0.5 * (v + w) * dt for p, v, w in zip(q, qd, slowed)], slowed


def main():
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else float("inf")
    stopping = []
    signal.signal(signal.SIGTERM, lambda *_: stopping.append(True))
    signal.signal(signal.SIGINT, lambda *_: stopping.append(True))
    node = open_node("python-backend")
    commands = service(node, "rally/backend/command", JointCommand, 0).subscriber_builder().create()
    states = service(node, "rally/backend/state", JointState, 1).publisher_builder().create()

    started = time.monotonic_ns()
    q, qd = list(REST), [0.0] * DOF
    accepted, accepted_at, holding = 0, 0, True
    rejected, last_rejection, sequence = 0, NONE, 0
    deadline = started + PERIOD_NS
    while not stopping and (time.monotonic_ns() - started) * 1e-9 < seconds:
        time.sleep(max(0.0, (deadline - time.monotonic_ns()) * 1e-9))
        deadline += PERIOD_NS
        now = time.monotonic_ns() - started  # the backend's clock
        while True:
            sample = commands.receive()
            if sample is None:
                break
            command = sample.payload().contents
            why = check(command, accepted, now)
            if why != NONE:
                rejected, last_rejection = rejected + 1, why
                continue
            if command.mode == TRACK:
                q, qd, holding = list(command.q), list(command.qd), False
            else:
                holding = True
            accepted, accepted_at, last_rejection = command.sequence, now, NONE
        timed_out = accepted > 0 and now - accepted_at > COMMAND_TIMEOUT_NS
        if timed_out:
            holding = True
        if holding:
            q, qd = braked(q, qd)
        flags = (HOLDING if holding else TRACKING) | (COMMAND_TIMEOUT if timed_out else 0)
        if last_rejection != NONE:
            flags |= REJECTED
        sequence += 1
        states.send_copy(
            JointState(
                sequence=sequence,
                timestamp_ns=now,  # stamped when measured
                q=F64x7(*q),
                qd=F64x7(*qd),
                torque=F64x7(*([0.0] * DOF)),
                status=flags,
                last_rejection=last_rejection,
                rejected_commands=rejected,
                command_sequence=accepted,
            )
        )
    print(f"python backend: {sequence} states, {rejected} commands rejected", file=sys.stderr)


if __name__ == "__main__":
    main()
