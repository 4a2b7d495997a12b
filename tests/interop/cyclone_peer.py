"""A CycloneDDS peer for the interop tests (run only inside a loopback-only network namespace).

  cyclone_peer.py receive COUNT TIMEOUT   print every sample of the method §5 topics as a JSON line
                                          until each topic has COUNT samples; exit 1 on timeout
  cyclone_peer.py receive_linear COUNT TIMEOUT
                                          the same for the linear plant's topics (rt/linear/...)
                                          and rt/linear/mpc/constraints
  cyclone_peer.py graph NS NAME TIMEOUT  wait until ros_discovery_info lists node NS/NAME with
                                          at least one reader and one writer (`ros2 node list`)
  cyclone_peer.py send TIMEOUT            publish a latched /quadrotor/reference and /clock at
                                          20 Hz until stdin closes or TIMEOUT seconds pass

Cyclone must be configured for loopback without multicast through CYCLONEDDS_URI.
"""
import dataclasses
import json
import os
import select
import sys
import time

from cyclonedds.core import Policy, Qos
from cyclonedds.domain import DomainParticipant
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration

import ros_types as t

CDR_V1 = Policy.DataRepresentation(use_cdrv0_representation=True)
BEST_EFFORT_5 = Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(5), CDR_V1)
BEST_EFFORT_1 = Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(1), CDR_V1)
RELIABLE_10 = Qos(
    Policy.Reliability.Reliable(max_blocking_time=duration(milliseconds=100)), Policy.History.KeepLast(10), CDR_V1
)
LATCHED = Qos(
    Policy.Reliability.Reliable(max_blocking_time=duration(milliseconds=100)),
    Policy.Durability.TransientLocal,
    Policy.History.KeepLast(1),
    CDR_V1,
)

# (DDS topic, type, QoS) as in method §5.
RECEIVED = [
    ("rt/quadrotor/state", t.Odometry, BEST_EFFORT_5),
    ("rt/quadrotor/cmd", t.WrenchStamped, RELIABLE_10),
    ("rt/clock", t.Clock, BEST_EFFORT_1),
    ("rt/ph/state", t.PhState, BEST_EFFORT_5),
]

# A user's linear plant (plant kind `linear`) and the constraint report, method §5.
RECEIVED_LINEAR = [
    ("rt/linear/state", t.LinearState, BEST_EFFORT_5),
    ("rt/linear/cmd", t.InputVector, RELIABLE_10),
    ("rt/linear/reference", t.ReferenceVector, LATCHED),
    ("rt/linear/mpc/constraints", t.ConstraintStats, RELIABLE_10),
]


def participant():
    if "CYCLONEDDS_URI" not in os.environ:
        sys.exit("refusing to start: CYCLONEDDS_URI (loopback only) is not set")
    return DomainParticipant(int(os.environ.get("ROS_DOMAIN_ID", "0")))


def receive(count, timeout, topics=RECEIVED):
    dp = participant()
    readers = [
        (name, DataReader(dp, Topic(dp, name, ty), qos=qos)) for name, ty, qos in topics
    ]
    seen = {name: 0 for name, _ in readers}
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        for name, reader in readers:
            for sample in reader.take(N=16):
                seen[name] += 1
                print(json.dumps({"topic": name, "msg": dataclasses.asdict(sample)}), flush=True)
        if all(n >= count for n in seen.values()):
            return 0
        time.sleep(0.005)
    print(f"timeout; received {seen}", file=sys.stderr)
    return 1


def graph(namespace, name, timeout):
    dp = participant()
    reader = DataReader(dp, Topic(dp, "ros_discovery_info", t.ParticipantEntitiesInfo), qos=LATCHED)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        for info in reader.take(N=16):
            for node in info.node_entities_info_seq:
                print(json.dumps({"namespace": node.node_namespace, "name": node.node_name,
                                  "readers": len(node.reader_gid_seq),
                                  "writers": len(node.writer_gid_seq)}), flush=True)
                if (node.node_namespace, node.node_name) == (namespace, name) \
                        and node.reader_gid_seq and node.writer_gid_seq:
                    return 0
        time.sleep(0.01)
    print(f"timeout: no node {namespace}/{name} in ros_discovery_info", file=sys.stderr)
    return 1


def send(timeout):
    dp = participant()
    reference = DataWriter(dp, Topic(dp, "rt/quadrotor/reference", t.PoseStamped), qos=LATCHED)
    clock = DataWriter(dp, Topic(dp, "rt/clock", t.Clock), qos=BEST_EFFORT_1)
    reference.write(
        t.PoseStamped(
            header=t.Header(stamp=t.Time(sec=12, nanosec=345), frame_id="world"),
            pose=t.Pose(
                position=t.Point(x=0.5, y=-0.25, z=1.5),
                orientation=t.Quaternion(x=0.0, y=0.0, z=0.38268343236508984, w=0.9238795325112867),
            ),
        )
    )
    print("ready", flush=True)
    deadline = time.monotonic() + timeout
    i = 0
    while time.monotonic() < deadline:
        clock.write(t.Clock(clock=t.Time(sec=100 + i, nanosec=500_000_000)))
        i += 1
        ready, _, _ = select.select([sys.stdin], [], [], 0.05)
        if ready and not sys.stdin.readline():
            break
    return 0


if __name__ == "__main__":
    mode = sys.argv[1]
    if mode == "receive":
        sys.exit(receive(int(sys.argv[2]), float(sys.argv[3])))
    elif mode == "receive_linear":
        sys.exit(receive(int(sys.argv[2]), float(sys.argv[3]), RECEIVED_LINEAR))
    elif mode == "graph":
        sys.exit(graph(sys.argv[2], sys.argv[3], float(sys.argv[4])))
    elif mode == "send":
        sys.exit(send(float(sys.argv[2])))
    sys.exit(f"unknown mode {mode}")
