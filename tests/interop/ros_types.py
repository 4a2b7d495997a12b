"""Static IDL types with ROS 2 (rmw) type names, for a CycloneDDS peer without ROS 2.

Field order and types follow the .msg files (see mpc_ros/interfaces and mpc_msgs/msg).
"""
from dataclasses import dataclass

from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import array, float64, int32, sequence, uint8, uint16, uint32


@dataclass
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: int32
    nanosec: uint32


@dataclass
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time
    frame_id: str


@dataclass
class Float64(IdlStruct, typename="std_msgs::msg::dds_::Float64_"):
    data: float64


@dataclass
class Point(IdlStruct, typename="geometry_msgs::msg::dds_::Point_"):
    x: float64
    y: float64
    z: float64


@dataclass
class Quaternion(IdlStruct, typename="geometry_msgs::msg::dds_::Quaternion_"):
    x: float64
    y: float64
    z: float64
    w: float64


@dataclass
class Pose(IdlStruct, typename="geometry_msgs::msg::dds_::Pose_"):
    position: Point
    orientation: Quaternion


@dataclass
class PoseWithCovariance(IdlStruct, typename="geometry_msgs::msg::dds_::PoseWithCovariance_"):
    pose: Pose
    covariance: array[float64, 36]


@dataclass
class PoseStamped(IdlStruct, typename="geometry_msgs::msg::dds_::PoseStamped_"):
    header: Header
    pose: Pose


@dataclass
class Vector3(IdlStruct, typename="geometry_msgs::msg::dds_::Vector3_"):
    x: float64
    y: float64
    z: float64


@dataclass
class Twist(IdlStruct, typename="geometry_msgs::msg::dds_::Twist_"):
    linear: Vector3
    angular: Vector3


@dataclass
class TwistWithCovariance(IdlStruct, typename="geometry_msgs::msg::dds_::TwistWithCovariance_"):
    twist: Twist
    covariance: array[float64, 36]


@dataclass
class Wrench(IdlStruct, typename="geometry_msgs::msg::dds_::Wrench_"):
    force: Vector3
    torque: Vector3


@dataclass
class WrenchStamped(IdlStruct, typename="geometry_msgs::msg::dds_::WrenchStamped_"):
    header: Header
    wrench: Wrench


@dataclass
class Odometry(IdlStruct, typename="nav_msgs::msg::dds_::Odometry_"):
    header: Header
    child_frame_id: str
    pose: PoseWithCovariance
    twist: TwistWithCovariance


@dataclass
class Clock(IdlStruct, typename="rosgraph_msgs::msg::dds_::Clock_"):
    clock: Time


@dataclass
class PhState(IdlStruct, typename="mpc_msgs::msg::dds_::PhState_"):
    header: Header
    acid: float64
    base: float64
    buffer: float64
    ph: float64


@dataclass
class FlowCommand(IdlStruct, typename="mpc_msgs::msg::dds_::FlowCommand_"):
    header: Header
    base_flow: float64


@dataclass
class SolverStats(IdlStruct, typename="mpc_msgs::msg::dds_::SolverStats_"):
    header: Header
    status: uint8
    iterations: uint32
    solve_time_us: float64
    cost: float64
    suboptimality_bound: float64
    model_weights: sequence[float64]


@dataclass
class LinearState(IdlStruct, typename="mpc_msgs::msg::dds_::LinearState_"):
    header: Header
    x: sequence[float64]
    y: sequence[float64]


@dataclass
class InputVector(IdlStruct, typename="mpc_msgs::msg::dds_::InputVector_"):
    header: Header
    u: sequence[float64]


@dataclass
class ReferenceVector(IdlStruct, typename="mpc_msgs::msg::dds_::ReferenceVector_"):
    header: Header
    values: sequence[float64]


@dataclass
class ConstraintStats(IdlStruct, typename="mpc_msgs::msg::dds_::ConstraintStats_"):
    header: Header
    qp_status: uint8
    iterations: uint32
    cost: float64
    soft_violation: float64
    hard_violation: float64
    active: uint16
    saturated: uint16
    relaxed_moves: uint32


# rmw_dds_common (Iron and newer: 16-byte GIDs), what `ros2 node list` reads from
# the DDS topic ros_discovery_info.
@dataclass
class Gid(IdlStruct, typename="rmw_dds_common::msg::dds_::Gid_"):
    data: array[uint8, 16]


@dataclass
class NodeEntitiesInfo(IdlStruct, typename="rmw_dds_common::msg::dds_::NodeEntitiesInfo_"):
    node_namespace: str
    node_name: str
    reader_gid_seq: sequence[Gid]
    writer_gid_seq: sequence[Gid]


@dataclass
class ParticipantEntitiesInfo(
    IdlStruct, typename="rmw_dds_common::msg::dds_::ParticipantEntitiesInfo_"
):
    gid: Gid
    node_entities_info_seq: sequence[NodeEntitiesInfo]
