cmake_minimum_required(VERSION 3.8)
project(mpc_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/PhState.msg"
  "msg/FlowCommand.msg"
  "msg/SolverStats.msg"
  "msg/LinearState.msg"
  "msg/InputVector.msg"
  "msg/ReferenceVector.msg"
  "msg/ConstraintStats.msg"
  DEPENDENCIES std_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
