"""A CycloneDDS peer for the interop tests against the real sim_node and mpc_node binaries
(tests/tests/interop_nodes.rs). Run only inside a loopback-only network namespace, with Cyclone
configured for 127.0.0.1 without multicast through CYCLONEDDS_URI (method §5).

  nodes_peer.py watch PLANT TIMEOUT [X Y Z YAW AFTER]
      Subscribe to /PLANT/state, /PLANT/cmd, /PLANT/mpc/stats, /PLANT/reference and /clock;
      print every sample as a JSON line {"topic", "msg"} (non-finite floats as strings). With
      X Y Z YAW AFTER: once a state stamped at or after AFTER seconds has arrived, publish that
      hover reference on /quadrotor/reference (reliable, transient local) and print
      {"event": "reference", "after": stamp}. Prints "ready" when its entities exist and runs
      until stdin closes or TIMEOUT seconds pass.

  nodes_peer.py clock TIMEOUT
      Drive a lone mpc_node (use_sim_time) with a /clock and a /quadrotor/state of our own,
      starting at 1000 s of simulated time: (1) 20 steps, each /clock then a state with the
      same stamp, waiting for the command and the SolverStats of that stamp; (2) /clock runs on
      20 more samples without a state, and from the first sample more than stale_periods (3)
      after the last state on, waits at each for its STALE_STATE report; (3) /clock stops for
      1 s of wall time (node time stops with it: it must not report); (4) one more clock +
      state, waiting for its command and SolverStats (control resumes). /clock (best effort)
      and the state are sent again every 250 ms until the answer comes. Prints every received
      command and SolverStats as JSON lines tagged with the phase in which they arrived (for
      information: the test judges them by their stamps), and the published clock stamps as
      {"event": "clock", ...}.

Exit status 0 on success, 1 on a timeout (with a line on stderr saying what was missing).
"""
import dataclasses
import json
import math
import os
import select
import sys
import time

from cyclonedds.core import Policy, Qos
from cyclonedds.domain import DomainParticipant
from cyclonedds.internal import InvalidSample
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration

import ros_types as t

CDR_V1 = Policy.DataRepresentation(use_cdrv0_representation=True)
# Readers keep everything they get: history depth is local and does not affect matching, and a
# slow Python loop must not lose samples that DDS delivered.
DEEP = Policy.History.KeepLast(100_000)
BEST_EFFORT_READER = Qos(Policy.Reliability.BestEffort, DEEP, CDR_V1)
RELIABLE_READER = Qos(Policy.Reliability.Reliable(max_blocking_time=duration(milliseconds=100)), DEEP, CDR_V1)
LATCHED_READER = Qos(
    Policy.Reliability.Reliable(max_blocking_time=duration(milliseconds=100)),
    Policy.Durability.TransientLocal,
    DEEP,
    CDR_V1,
)
# Writers as method §5's table.
CLOCK_WRITER = Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(1), CDR_V1)
STATE_WRITER = Qos(
    Policy.Reliability.Reliable(max_blocking_time=duration(milliseconds=100)),
    Policy.History.KeepLast(10),
    CDR_V1,
)
LATCHED_WRITER = Qos(
    Policy.Reliability.Reliable(max_blocking_time=duration(milliseconds=100)),
    Policy.Durability.TransientLocal,
    Policy.History.KeepLast(1),
    CDR_V1,
)

SAMPLE_S = 0.05
CLOCK_BASE_S = 1000
# mpc_msgs/msg/SolverStats.msg
STATUS_STALE_STATE = 4
# mpc_node's default stale_periods: the first STALE_STATE report is at the first clock tick more
# than this many samples after the last state.
STALE_PERIODS = 3
RESEND_S = 0.25


def participant():
    if "CYCLONEDDS_URI" not in os.environ:
        sys.exit("refusing to start: CYCLONEDDS_URI (loopback only) is not set")
    return DomainParticipant(int(os.environ.get("ROS_DOMAIN_ID", "0")))


def finite_only(v):
    """`v` with every NaN/inf float replaced by its name as a string (strict JSON has none)."""
    if isinstance(v, float) and not math.isfinite(v):
        return repr(v)
    if isinstance(v, dict):
        return {k: finite_only(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [finite_only(x) for x in v]
    return v


def emit(obj):
    print(json.dumps(finite_only(obj), allow_nan=False), flush=True)


def stamp_s(time_msg):
    return time_msg.sec + time_msg.nanosec * 1e-9


def stdin_closed(timeout_s):
    ready, _, _ = select.select([sys.stdin], [], [], timeout_s)
    return bool(ready) and not sys.stdin.readline()


def hover_reference(x, y, z, yaw):
    return t.PoseStamped(
        header=t.Header(stamp=t.Time(sec=0, nanosec=0), frame_id="world"),
        pose=t.Pose(
            position=t.Point(x=x, y=y, z=z),
            orientation=t.Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)),
        ),
    )


def watch(plant, timeout, reference):
    dp = participant()
    state_type, cmd_type = {
        "quadrotor": (t.Odometry, t.WrenchStamped),
        "ph": (t.PhState, t.FlowCommand),
    }[plant]
    topics = [
        (f"rt/{plant}/state", state_type, BEST_EFFORT_READER),
        (f"rt/{plant}/cmd", cmd_type, RELIABLE_READER),
        (f"rt/{plant}/mpc/stats", t.SolverStats, RELIABLE_READER),
        ("rt/clock", t.Clock, BEST_EFFORT_READER),
    ]
    reference_type = {"quadrotor": t.PoseStamped, "ph": t.Float64}[plant]
    topics.append((f"rt/{plant}/reference", reference_type, LATCHED_READER))
    readers = [(name, DataReader(dp, Topic(dp, name, ty), qos=qos)) for name, ty, qos in topics]
    # The writer lives until we return: a deleted transient-local writer takes its sample with it.
    writer = None
    if reference is not None:
        writer = DataWriter(
            dp, Topic(dp, "rt/quadrotor/reference", t.PoseStamped), qos=LATCHED_WRITER
        )
    written = False
    emit("ready")
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        for name, reader in readers:
            for sample in reader.take(N=256):
                if isinstance(sample, InvalidSample):
                    # A state change without data (a writer left, e.g. sim_node exiting).
                    continue
                emit({"topic": name, "msg": dataclasses.asdict(sample)})
                if (
                    writer is not None
                    and not written
                    and name.endswith("/state")
                    and stamp_s(sample.header.stamp) >= reference[4] - 1e-9
                ):
                    writer.write(hover_reference(*reference[:4]))
                    written = True
                    emit({"event": "reference", "after": stamp_s(sample.header.stamp)})
        if stdin_closed(0.005):
            return 0
    print("timeout: stdin was never closed", file=sys.stderr)
    return 1


def odometry(stamp):
    zero_cov = [0.0] * 36
    return t.Odometry(
        header=t.Header(stamp=stamp, frame_id="world"),
        child_frame_id="base_link",
        pose=t.PoseWithCovariance(
            pose=t.Pose(
                position=t.Point(x=0.1, y=-0.2, z=1.2),
                orientation=t.Quaternion(x=0.0, y=0.0, z=0.0, w=1.0),
            ),
            covariance=zero_cov,
        ),
        twist=t.TwistWithCovariance(
            twist=t.Twist(
                linear=t.Vector3(x=0.0, y=0.0, z=0.0), angular=t.Vector3(x=0.0, y=0.0, z=0.0)
            ),
            covariance=zero_cov,
        ),
    )


def sim_time(k):
    ns = round(k * SAMPLE_S * 1e9)
    return t.Time(sec=CLOCK_BASE_S + ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def clock(timeout):
    dp = participant()
    clk = DataWriter(dp, Topic(dp, "rt/clock", t.Clock), qos=CLOCK_WRITER)
    state = DataWriter(dp, Topic(dp, "rt/quadrotor/state", t.Odometry), qos=STATE_WRITER)
    cmd = DataReader(dp, Topic(dp, "rt/quadrotor/cmd", t.WrenchStamped), qos=RELIABLE_READER)
    stats = DataReader(dp, Topic(dp, "rt/quadrotor/mpc/stats", t.SolverStats), qos=RELIABLE_READER)
    deadline = time.monotonic() + timeout

    def matched():
        return (
            len(clk.get_matched_subscriptions()) >= 1
            and len(state.get_matched_subscriptions()) >= 1
            and len(cmd.get_matched_publications()) >= 1
            and len(stats.get_matched_publications()) >= 1
        )

    while not matched():
        if time.monotonic() > deadline:
            print("timeout: mpc_node not matched", file=sys.stderr)
            return 1
        time.sleep(0.02)
    emit("ready")
    phase = "before_clock"
    # Let the node match us back; without /clock its time has not started, so it must stay
    # silent (no NO_STATE reports on the wall clock).
    time.sleep(0.5)

    def drain():
        got = []
        for topic, reader in (("cmd", cmd), ("stats", stats)):
            for sample in reader.take(N=256):
                if isinstance(sample, InvalidSample):
                    continue
                msg = dataclasses.asdict(sample)
                emit({"topic": topic, "phase": phase, "msg": msg})
                got.append((topic, sample))
        return got

    def publish_clock(k):
        clk.write(t.Clock(clock=sim_time(k)))
        emit({"event": "clock", "phase": phase, "stamp": dataclasses.asdict(sim_time(k))})

    def until(k, what, resend):
        """Waits until drain() returns a message stamped sim_time(k) for which what(topic, sample)
        holds, for each predicate in `what`; calls resend() now and every RESEND_S until then."""
        stamp = sim_time(k)
        missing = list(what)
        sent = 0.0
        while time.monotonic() < deadline:
            if time.monotonic() - sent > RESEND_S:
                resend()
                sent = time.monotonic()
            for topic, sample in drain():
                if sample.header.stamp == stamp:
                    missing = [p for p in missing if not p(topic, sample)]
            if not missing:
                return True
            time.sleep(0.002)
        return False

    def is_cmd(topic, _):
        return topic == "cmd"

    def is_stats(topic, _):
        return topic == "stats"

    def is_stale(topic, sample):
        return topic == "stats" and sample.status == STATUS_STALE_STATE

    def is_solved(topic, sample):
        # CONVERGED or MAX_ITERATIONS: a control step, not a report the clock alone caused.
        return topic == "stats" and sample.status <= 1

    def step(k, stats=is_stats):
        def resend():
            # The first state can be lost while the peers finish matching (the node answers a
            # repeated stamp with the same command).
            publish_clock(k)
            state.write(odometry(sim_time(k)))

        if until(k, [is_cmd, stats], resend):
            return True
        print(f"timeout: no command and stats for step {k}", file=sys.stderr)
        return False

    drain()
    phase = "control"
    for k in range(20):
        if not step(k):
            return 1
    phase = "stale"
    for k in range(20, 40):
        if k <= 19 + STALE_PERIODS:
            publish_clock(k)
            time.sleep(0.03)
            drain()
        elif not until(k, [is_stale], lambda k=k: publish_clock(k)):
            print(f"timeout: no STALE_STATE report at clock step {k}", file=sys.stderr)
            return 1
    phase = "paused"
    paused_until = time.monotonic() + 1.0
    while time.monotonic() < paused_until:
        drain()
        time.sleep(0.01)
    phase = "resumed"
    # The new clock tick can reach the node before the state does; it then reports STALE_STATE
    # at that tick first. Control has resumed once a solved step is reported at it.
    if not step(40, is_solved):
        return 1
    drain()
    return 0


if __name__ == "__main__":
    mode = sys.argv[1]
    if mode == "watch":
        ref = [float(v) for v in sys.argv[4:9]] if len(sys.argv) > 4 else None
        sys.exit(watch(sys.argv[2], float(sys.argv[3]), ref))
    elif mode == "clock":
        sys.exit(clock(float(sys.argv[2])))
    sys.exit(f"unknown mode {mode}")
