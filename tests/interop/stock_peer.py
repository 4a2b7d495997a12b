"""A CycloneDDS peer that behaves like stock ROS 2 endpoints, for tests/tests/interop_stock_qos.rs
(issue 11: fit a stock ROS 2 graph). Run only inside a loopback-only network namespace, with
Cyclone configured for 127.0.0.1 without multicast through CYCLONEDDS_URI (method §5).

rclcpp's default QoS (rclcpp::QoS(10), rmw_qos_profile_default) is reliable, volatile, keep last
10, for publishers and subscriptions alike; its clock QoS (rclcpp::ClockQoS) is best effort,
volatile, keep last 1.

  stock_peer.py graph TIMEOUT
      Read the DDS builtin topics DCPSPublication and DCPSSubscription (what `ros2 topic list -t`
      and `ros2 topic info -v` are built on) until stdin closes, and print every endpoint of the
      other participants, as it is discovered, as a JSON line {"kind": "writer"|"reader",
      "topic", "type", "reliability", "durability", "history", "depth"} (QoS as discovery
      announced it; a policy not announced is its DDS default). Prints "ready" first.

  stock_peer.py listen PLANT TIMEOUT
      Subscribe like `rclcpp::create_subscription(topic, 10)` (reliable, volatile; the history
      kept deep, which matching ignores, so that a slow Python loop loses nothing) to
      /PLANT/state, /PLANT/cmd, /PLANT/mpc/stats, and to /clock with rclcpp's clock QoS; print
      every sample as {"topic", "msg"} until stdin closes. Prints "ready" first.

  stock_peer.py steer X Y Z YAW AFTER TIMEOUT
      As `listen quadrotor` (but /quadrotor/state read best effort), and publish a hover reference on /quadrotor/reference like
      `rclcpp::create_publisher<PoseStamped>(topic, 10)` (reliable, volatile, keep last 10) once
      a state stamped at or after AFTER seconds arrived and the writer is matched with a
      reader; print {"event": "reference", "after": stamp, "matched": n}. Before that, a
      best-effort reference writer (rclcpp::SensorDataQoS) exists from the start: it offers less
      than our reliable reader requests, so the node must report the incompatible QoS in its log.

Exit status 0 on success, 1 on a timeout (with a line on stderr saying what was missing).
"""
import dataclasses
import json
import math
import os
import select
import sys
import time

from cyclonedds.builtin import (
    BuiltinDataReader,
    BuiltinTopicDcpsPublication,
    BuiltinTopicDcpsSubscription,
)
from cyclonedds.core import Policy, Qos
from cyclonedds.domain import DomainParticipant
from cyclonedds.internal import InvalidSample
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration

import ros_types as t

CDR_V1 = Policy.DataRepresentation(use_cdrv0_representation=True)
RELIABLE = Policy.Reliability.Reliable(max_blocking_time=duration(milliseconds=100))
# rclcpp's default subscription (history depth is local and not matched: kept deep here).
DEFAULT_READER = Qos(RELIABLE, Policy.Durability.Volatile, Policy.History.KeepLast(100_000), CDR_V1)
# rclcpp's default publisher.
DEFAULT_WRITER = Qos(RELIABLE, Policy.Durability.Volatile, Policy.History.KeepLast(10), CDR_V1)
# rclcpp::ClockQoS for the /clock subscription (deep for the same reason).
CLOCK_READER = Qos(
    Policy.Reliability.BestEffort, Policy.Durability.Volatile, Policy.History.KeepLast(100_000), CDR_V1
)
# rclcpp::SensorDataQoS: best effort, volatile, keep last 5.
SENSOR_WRITER = Qos(
    Policy.Reliability.BestEffort, Policy.Durability.Volatile, Policy.History.KeepLast(5), CDR_V1
)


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


def stdin_closed(timeout_s):
    ready, _, _ = select.select([sys.stdin], [], [], timeout_s)
    return bool(ready) and not sys.stdin.readline()


def policy_name(p):
    # "Reliability.BestEffort" -> "best_effort", "Durability.TransientLocal" -> "transient_local"
    name = p.__class__.__name__.split(".")[-1]
    return "".join("_" + c.lower() if c.isupper() else c for c in name).lstrip("_")


def describe(kind, e):
    qos = e.qos
    reliability = qos[Policy.Reliability]
    durability = qos[Policy.Durability]
    history = qos[Policy.History]
    # DDS defaults of policies an endpoint did not announce (DDS 1.4 §2.2.3): writers reliable,
    # readers best effort, both volatile and keep last 1.
    return {
        "kind": kind,
        "topic": e.topic_name,
        "type": e.type_name,
        "reliability": policy_name(reliability)
        if reliability is not None
        else ("reliable" if kind == "writer" else "best_effort"),
        "durability": policy_name(durability) if durability is not None else "volatile",
        "history": policy_name(history) if history is not None else "keep_last",
        "depth": getattr(history, "depth", 1) if history is not None else 1,
    }


def graph(timeout):
    dp = participant()
    own = str(dp.guid)
    readers = [
        ("writer", BuiltinDataReader(dp, BuiltinTopicDcpsPublication)),
        ("reader", BuiltinDataReader(dp, BuiltinTopicDcpsSubscription)),
    ]
    seen = {}
    emit("ready")
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        for kind, reader in readers:
            for e in reader.take(N=256):
                if isinstance(e, InvalidSample) or not getattr(e, "topic_name", None):
                    continue
                if str(e.participant_key) == own:
                    continue
                endpoint = describe(kind, e)
                if seen.get((kind, str(e.key))) != endpoint:
                    seen[(kind, str(e.key))] = endpoint
                    emit(endpoint)
        if stdin_closed(0.01):
            return 0
    print("timeout: stdin was never closed", file=sys.stderr)
    return 1


def hover_reference(x, y, z, yaw):
    return t.PoseStamped(
        header=t.Header(stamp=t.Time(sec=0, nanosec=0), frame_id="world"),
        pose=t.Pose(
            position=t.Point(x=x, y=y, z=z),
            orientation=t.Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)),
        ),
    )


def listen(plant, timeout, reference=None):
    dp = participant()
    state_type, cmd_type = {
        "quadrotor": (t.Odometry, t.WrenchStamped),
        "ph": (t.PhState, t.FlowCommand),
    }[plant]
    # `steer` reads states best effort (matching any writer), so that what it shows depends
    # only on the reference's QoS.
    state_qos = DEFAULT_READER if reference is None else CLOCK_READER
    topics = [
        (f"rt/{plant}/state", state_type, state_qos),
        (f"rt/{plant}/cmd", cmd_type, DEFAULT_READER),
        (f"rt/{plant}/mpc/stats", t.SolverStats, DEFAULT_READER),
        ("rt/clock", t.Clock, CLOCK_READER),
    ]
    readers = [(name, DataReader(dp, Topic(dp, name, ty), qos=qos)) for name, ty, qos in topics]
    writer = sensor = None
    if reference is not None:
        ref_topic = Topic(dp, "rt/quadrotor/reference", t.PoseStamped)
        # Kept until we return: the incompatible offer stays visible to the node all along.
        sensor = DataWriter(dp, ref_topic, qos=SENSOR_WRITER)
        writer = DataWriter(dp, ref_topic, qos=DEFAULT_WRITER)
    written = False
    emit("ready")
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        for name, reader in readers:
            for sample in reader.take(N=256):
                if isinstance(sample, InvalidSample):
                    continue
                emit({"topic": name, "msg": dataclasses.asdict(sample)})
                if (
                    writer is not None
                    and not written
                    and name.endswith("/state")
                    and sample.header.stamp.sec + sample.header.stamp.nanosec * 1e-9
                    >= reference[4] - 1e-9
                ):
                    # A volatile writer's sample reaches only readers matched when it is written.
                    matched = len(writer.get_matched_subscriptions())
                    if matched == 0:
                        continue
                    writer.write(hover_reference(*reference[:4]))
                    written = True
                    after = sample.header.stamp.sec + sample.header.stamp.nanosec * 1e-9
                    emit({"event": "reference", "after": after, "matched": matched})
        if stdin_closed(0.005):
            return 0
    print("timeout: stdin was never closed", file=sys.stderr)
    return 1


if __name__ == "__main__":
    mode = sys.argv[1]
    if mode == "graph":
        sys.exit(graph(float(sys.argv[2])))
    elif mode == "listen":
        sys.exit(listen(sys.argv[2], float(sys.argv[3])))
    elif mode == "steer":
        ref = [float(v) for v in sys.argv[2:7]]
        sys.exit(listen("quadrotor", float(sys.argv[7]), ref))
    sys.exit(f"unknown mode {mode}")
