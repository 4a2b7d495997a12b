"""A CycloneDDS client of the rcl_interfaces parameter services of our nodes, as a ROS 2 node on
rmw_cyclonedds calls them (tests/tests/interop_params.rs). Run only inside a loopback-only
network namespace, with Cyclone configured for 127.0.0.1 without multicast (CYCLONEDDS_URI).

  params_peer.py run TIMEOUT

Expects a lone mpc_node (quadrotor, use_sim_time) on domain 0 and a sim_node (pH) on domain 1
(its /clock stays off the controller's domain). The rcl_interfaces request and reply types are
defined here as static IDL under their ROS 2 names (rcl_interfaces::srv::dds_::GetParameters_
Request_ …); the service topics are rq/<node>/<service>Request and rr/<node>/<service>Reply.
As rmw_cyclonedds does, every request and reply starts with the request header: the client's
64-bit id and the request's sequence number; a reply is ours when both match.

Steps (every answer printed as a JSON line, for the test to judge):
 1. list, describe, get and get_parameter_types on both nodes; a set on the simulator (all its
    parameters are read-only).
 2. Drive mpc_node for 10 steps: /clock and a quadrotor state (near hover, moving) with the
    same stamp, waiting for the command of that stamp. Every state sent and command received is
    printed ({"event": "state"|"cmd", "k", "msg"}).
 3. A valid set_parameters (controller.output_weights with z weighted 40 instead of 10).
 4. 10 more steps.
 5. Invalid sets: a negative weight, a zero rate weight, a string for a weight list, the
    read-only plant, an undeclared name, a reference envelope below the reference in use, an
    atomic set of a valid iteration count with a negative weight, an iteration count outside its
    range. Then get of the two parameters involved.
 6. 10 more steps.
 7. {"event": "replies", ...}: how many replies came for each request (exactly one each).

Exit status 0 when every call was answered, 1 on a timeout (with a line on stderr).
"""
import dataclasses
import json
import math
import os
import sys
import time
from dataclasses import dataclass

from cyclonedds.core import Policy, Qos
from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import float64, int64, sequence, uint8, uint64
from cyclonedds.internal import InvalidSample
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration

import ros_types as t

CDR_V1 = Policy.DataRepresentation(use_cdrv0_representation=True)
# rmw_qos_profile_services_default: reliable, volatile, keep last 10.
SERVICE_QOS = Qos(
    Policy.Reliability.Reliable(max_blocking_time=duration(milliseconds=100)),
    Policy.Durability.Volatile,
    Policy.History.KeepLast(10),
    CDR_V1,
)
CLOCK_WRITER = Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(1), CDR_V1)
# Reliable: matches a best-effort or a reliable state reader alike.
STATE_WRITER = Qos(
    Policy.Reliability.Reliable(max_blocking_time=duration(milliseconds=100)),
    Policy.History.KeepLast(10),
    CDR_V1,
)
RELIABLE_READER = Qos(
    Policy.Reliability.Reliable(max_blocking_time=duration(milliseconds=100)),
    Policy.History.KeepLast(100_000),
    CDR_V1,
)
CLIENT_ID = 0x0123456789ABCDEF
SAMPLE_S = 0.05
CLOCK_BASE_S = 1000
RESEND_S = 0.25
MPC = "/quadrotor/mpc_node"
SIM = "/ph/sim_node"

# rcl_interfaces/msg/ParameterType
NOT_SET, BOOL, INTEGER, DOUBLE, STRING = 0, 1, 2, 3, 4
BYTE_ARRAY, BOOL_ARRAY, INTEGER_ARRAY, DOUBLE_ARRAY, STRING_ARRAY = 5, 6, 7, 8, 9


@dataclass
class ParameterValue(IdlStruct, typename="rcl_interfaces::msg::dds_::ParameterValue_"):
    type: uint8
    bool_value: bool
    integer_value: int64
    double_value: float64
    string_value: str
    byte_array_value: sequence[uint8]
    bool_array_value: sequence[bool]
    integer_array_value: sequence[int64]
    double_array_value: sequence[float64]
    string_array_value: sequence[str]


@dataclass
class Parameter(IdlStruct, typename="rcl_interfaces::msg::dds_::Parameter_"):
    name: str
    value: ParameterValue


@dataclass
class FloatingPointRange(IdlStruct, typename="rcl_interfaces::msg::dds_::FloatingPointRange_"):
    from_value: float64
    to_value: float64
    step: float64


@dataclass
class IntegerRange(IdlStruct, typename="rcl_interfaces::msg::dds_::IntegerRange_"):
    from_value: int64
    to_value: int64
    step: uint64


@dataclass
class ParameterDescriptor(IdlStruct, typename="rcl_interfaces::msg::dds_::ParameterDescriptor_"):
    name: str
    type: uint8
    description: str
    additional_constraints: str
    read_only: bool
    dynamic_typing: bool
    floating_point_range: sequence[FloatingPointRange, 1]
    integer_range: sequence[IntegerRange, 1]


@dataclass
class SetParametersResult(IdlStruct, typename="rcl_interfaces::msg::dds_::SetParametersResult_"):
    successful: bool
    reason: str


@dataclass
class ListParametersResult(IdlStruct, typename="rcl_interfaces::msg::dds_::ListParametersResult_"):
    names: sequence[str]
    prefixes: sequence[str]


# Requests and replies: the rmw_cyclonedds header (client id, sequence number), then the
# service's fields.
@dataclass
class ListParameters_Request(IdlStruct, typename="rcl_interfaces::srv::dds_::ListParameters_Request_"):
    client_id: uint64
    sequence_number: int64
    prefixes: sequence[str]
    depth: uint64


@dataclass
class ListParameters_Response(IdlStruct, typename="rcl_interfaces::srv::dds_::ListParameters_Response_"):
    client_id: uint64
    sequence_number: int64
    result: ListParametersResult


@dataclass
class DescribeParameters_Request(IdlStruct, typename="rcl_interfaces::srv::dds_::DescribeParameters_Request_"):
    client_id: uint64
    sequence_number: int64
    names: sequence[str]


@dataclass
class DescribeParameters_Response(IdlStruct, typename="rcl_interfaces::srv::dds_::DescribeParameters_Response_"):
    client_id: uint64
    sequence_number: int64
    descriptors: sequence[ParameterDescriptor]


@dataclass
class GetParameters_Request(IdlStruct, typename="rcl_interfaces::srv::dds_::GetParameters_Request_"):
    client_id: uint64
    sequence_number: int64
    names: sequence[str]


@dataclass
class GetParameters_Response(IdlStruct, typename="rcl_interfaces::srv::dds_::GetParameters_Response_"):
    client_id: uint64
    sequence_number: int64
    values: sequence[ParameterValue]


@dataclass
class GetParameterTypes_Request(IdlStruct, typename="rcl_interfaces::srv::dds_::GetParameterTypes_Request_"):
    client_id: uint64
    sequence_number: int64
    names: sequence[str]


@dataclass
class GetParameterTypes_Response(IdlStruct, typename="rcl_interfaces::srv::dds_::GetParameterTypes_Response_"):
    client_id: uint64
    sequence_number: int64
    types: sequence[uint8]


@dataclass
class SetParameters_Request(IdlStruct, typename="rcl_interfaces::srv::dds_::SetParameters_Request_"):
    client_id: uint64
    sequence_number: int64
    parameters: sequence[Parameter]


@dataclass
class SetParameters_Response(IdlStruct, typename="rcl_interfaces::srv::dds_::SetParameters_Response_"):
    client_id: uint64
    sequence_number: int64
    results: sequence[SetParametersResult]


@dataclass
class SetParametersAtomically_Request(
    IdlStruct, typename="rcl_interfaces::srv::dds_::SetParametersAtomically_Request_"
):
    client_id: uint64
    sequence_number: int64
    parameters: sequence[Parameter]


@dataclass
class SetParametersAtomically_Response(
    IdlStruct, typename="rcl_interfaces::srv::dds_::SetParametersAtomically_Response_"
):
    client_id: uint64
    sequence_number: int64
    result: SetParametersResult


SERVICES = {
    "list_parameters": (ListParameters_Request, ListParameters_Response),
    "describe_parameters": (DescribeParameters_Request, DescribeParameters_Response),
    "get_parameters": (GetParameters_Request, GetParameters_Response),
    "get_parameter_types": (GetParameterTypes_Request, GetParameterTypes_Response),
    "set_parameters": (SetParameters_Request, SetParameters_Response),
    "set_parameters_atomically": (SetParametersAtomically_Request, SetParametersAtomically_Response),
}


def value(kind, v):
    pv = ParameterValue(
        type=kind,
        bool_value=False,
        integer_value=0,
        double_value=0.0,
        string_value="",
        byte_array_value=[],
        bool_array_value=[],
        integer_array_value=[],
        double_array_value=[],
        string_array_value=[],
    )
    field = {
        BOOL: "bool_value",
        INTEGER: "integer_value",
        DOUBLE: "double_value",
        STRING: "string_value",
        DOUBLE_ARRAY: "double_array_value",
        STRING_ARRAY: "string_array_value",
    }[kind]
    setattr(pv, field, v)
    return pv


def finite_only(v):
    if isinstance(v, float) and not math.isfinite(v):
        return repr(v)
    if isinstance(v, dict):
        return {k: finite_only(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [finite_only(x) for x in v]
    return v


def emit(obj):
    print(json.dumps(finite_only(obj), allow_nan=False), flush=True)


class Timeout(Exception):
    pass


class Clients:
    """The six service clients of one node, on one participant."""

    def __init__(self, dp, node, deadline):
        self.node = node
        self.deadline = deadline
        self.endpoints = {}
        for service, (req, resp) in SERVICES.items():
            w = DataWriter(dp, Topic(dp, f"rq{node}/{service}Request", req), qos=SERVICE_QOS)
            r = DataReader(dp, Topic(dp, f"rr{node}/{service}Reply", resp), qos=SERVICE_QOS)
            self.endpoints[service] = (req, w, r)
        self.sequence = 0
        # Replies received per (service, sequence number), duplicates included.
        self.replies = {}

    def wait_matched(self):
        while True:
            if all(
                len(w.get_matched_subscriptions()) >= 1 and len(r.get_matched_publications()) >= 1
                for _, w, r in self.endpoints.values()
            ):
                return
            if time.monotonic() > self.deadline:
                raise Timeout(f"the parameter services of {self.node} did not match")
            time.sleep(0.02)

    def drain(self, service):
        _, _, r = self.endpoints[service]
        got = []
        for s in r.take(N=64):
            if isinstance(s, InvalidSample):
                continue
            key = f"{service}/{s.sequence_number}"
            if s.client_id == CLIENT_ID:
                self.replies[key] = self.replies.get(key, 0) + 1
            got.append(s)
        return got

    def call(self, service, **fields):
        req, w, _ = self.endpoints[service]
        self.sequence += 1
        seq = self.sequence
        w.write(req(client_id=CLIENT_ID, sequence_number=seq, **fields))
        while time.monotonic() < self.deadline:
            for s in self.drain(service):
                if s.client_id == CLIENT_ID and s.sequence_number == seq:
                    reply = dataclasses.asdict(s)
                    del reply["client_id"], reply["sequence_number"]
                    emit(
                        {
                            "event": service,
                            "node": self.node,
                            "request": {k: plain(v) for k, v in fields.items()},
                            "reply": reply,
                        }
                    )
                    return s
            time.sleep(0.002)
        raise Timeout(f"no reply from {self.node}/{service}")


def plain(v):
    """Dataclasses (and lists of them) as dicts, for JSON."""
    if dataclasses.is_dataclass(v):
        return dataclasses.asdict(v)
    if isinstance(v, list):
        return [plain(x) for x in v]
    return v


def introspect(c):
    names = c.call("list_parameters", prefixes=[], depth=0).result.names
    c.call("describe_parameters", names=list(names))
    c.call("get_parameters", names=list(names))
    c.call("get_parameter_types", names=list(names))
    # rclcpp's depth rule: with prefix "controller" and depth 2, the parameters one level down.
    c.call("list_parameters", prefixes=["controller"], depth=2)


def sim_time(k):
    ns = round(k * SAMPLE_S * 1e9)
    return t.Time(sec=CLOCK_BASE_S + ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def odometry(k):
    """Near hover at z = 1, moving: offsets decaying by 0.9 per step."""
    d = 0.9**k
    roll, pitch, yaw = -0.01 * d, 0.01 * d, 0.02 * d
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    q = t.Quaternion(
        x=sr * cp * cy - cr * sp * sy,
        y=cr * sp * cy + sr * cp * sy,
        z=cr * cp * sy - sr * sp * cy,
        w=cr * cp * cy + sr * sp * sy,
    )
    zero_cov = [0.0] * 36
    return t.Odometry(
        header=t.Header(stamp=sim_time(k), frame_id="world"),
        child_frame_id="base_link",
        pose=t.PoseWithCovariance(
            pose=t.Pose(position=t.Point(x=0.01 * d, y=-0.02 * d, z=0.9 + 0.02 * d), orientation=q),
            covariance=zero_cov,
        ),
        twist=t.TwistWithCovariance(
            twist=t.Twist(
                linear=t.Vector3(x=0.01 * d, y=0.0, z=-0.01 * d),
                angular=t.Vector3(x=0.0, y=0.0, z=0.0),
            ),
            covariance=zero_cov,
        ),
    )


class Loop:
    def __init__(self, dp, deadline):
        self.deadline = deadline
        self.clock = DataWriter(dp, Topic(dp, "rt/clock", t.Clock), qos=CLOCK_WRITER)
        self.state = DataWriter(dp, Topic(dp, "rt/quadrotor/state", t.Odometry), qos=STATE_WRITER)
        self.cmd = DataReader(dp, Topic(dp, "rt/quadrotor/cmd", t.WrenchStamped), qos=RELIABLE_READER)

    def wait_matched(self):
        while not (
            len(self.clock.get_matched_subscriptions()) >= 1
            and len(self.state.get_matched_subscriptions()) >= 1
            and len(self.cmd.get_matched_publications()) >= 1
        ):
            if time.monotonic() > self.deadline:
                raise Timeout("mpc_node's topics did not match")
            time.sleep(0.02)

    def step(self, k):
        stamp = sim_time(k)
        msg = odometry(k)
        sent = 0.0
        emitted = False
        while time.monotonic() < self.deadline:
            if time.monotonic() - sent > RESEND_S:
                # A sample sent while the endpoints finish matching can be lost; the node answers
                # a repeated stamp with the same command.
                self.clock.write(t.Clock(clock=stamp))
                self.state.write(msg)
                sent = time.monotonic()
                if not emitted:
                    emit({"event": "state", "k": k, "msg": dataclasses.asdict(msg)})
                    emitted = True
            for s in self.cmd.take(N=64):
                if isinstance(s, InvalidSample):
                    continue
                if s.header.stamp == stamp:
                    emit({"event": "cmd", "k": k, "msg": dataclasses.asdict(s)})
                    return
            time.sleep(0.002)
        raise Timeout(f"no command for step {k}")


def param(name, kind, v):
    return Parameter(name=name, value=value(kind, v))


def run(timeout):
    if "CYCLONEDDS_URI" not in os.environ:
        sys.exit("refusing to start: CYCLONEDDS_URI (loopback only) is not set")
    deadline = time.monotonic() + timeout
    dp = DomainParticipant(0)
    sim_dp = DomainParticipant(1)
    emit({"event": "participant", "guid": str(dp.guid)})
    mpc = Clients(dp, MPC, deadline)
    sim = Clients(sim_dp, SIM, deadline)
    loop = Loop(dp, deadline)
    try:
        mpc.wait_matched()
        sim.wait_matched()
        loop.wait_matched()
        emit("ready")
        introspect(mpc)
        introspect(sim)
        sim.call("set_parameters", parameters=[param("duration", DOUBLE, 5.0)])
        for k in range(10):
            loop.step(k)
        heavier = [10.0, 10.0, 40.0, 1.0, 1.0, 3.0]
        mpc.call("set_parameters", parameters=[param("controller.output_weights", DOUBLE_ARRAY, heavier)])
        for k in range(10, 20):
            loop.step(k)
        negative = [10.0, 10.0, -1.0, 1.0, 1.0, 3.0]
        mpc.call("set_parameters", parameters=[param("controller.output_weights", DOUBLE_ARRAY, negative)])
        mpc.call("set_parameters", parameters=[param("controller.input_rate_weights", DOUBLE_ARRAY, [1.0, 0.0, 1.0, 1.0])])
        mpc.call("set_parameters", parameters=[param("controller.output_weights", STRING, "heavy")])
        mpc.call("set_parameters", parameters=[param("plant", STRING, "ph")])
        mpc.call("set_parameters", parameters=[param("controller.no_such_parameter", DOUBLE, 1.0)])
        # Designs, but excludes the reference in use (z = 1): the control loop refuses the swap.
        low_ceiling = [10.0, 10.0, 0.5, 0.5, 0.5, math.pi]
        mpc.call("set_parameters", parameters=[param("controller.reference_max", DOUBLE_ARRAY, low_ceiling)])
        mpc.call(
            "set_parameters_atomically",
            parameters=[
                param("controller.solver.iterations", INTEGER, 5),
                param("controller.output_weights", DOUBLE_ARRAY, negative),
            ],
        )
        mpc.call("set_parameters", parameters=[param("controller.solver.iterations", INTEGER, 0)])
        mpc.call("get_parameters", names=["controller.output_weights", "controller.solver.iterations"])
        for k in range(20, 30):
            loop.step(k)
        # Late duplicates would have arrived by now.
        time.sleep(0.3)
        for c in (mpc, sim):
            for service in SERVICES:
                c.drain(service)
        emit({"event": "replies", "mpc": mpc.replies, "sim": sim.replies})
    except Timeout as e:
        print(f"timeout: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    if sys.argv[1] == "run":
        sys.exit(run(float(sys.argv[2])))
    sys.exit(f"unknown mode {sys.argv[1]}")
