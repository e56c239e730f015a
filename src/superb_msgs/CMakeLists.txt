cmake_minimum_required(VERSION 3.16)
project(superb_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(trajectory_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/LoadCellBlock.msg"
  "msg/DriveAxisState.msg"
  "msg/DriveState.msg"
  "msg/EndEffectorState.msg"
  "msg/ProfileSpec.msg"
  "msg/ExperimentSpec.msg"
  "msg/ExperimentStatus.msg"
  "msg/RunMetadata.msg"
  "msg/LoadCellDisplayStatus.msg"
  "srv/ForwardKinematics.srv"
  "srv/InverseKinematics.srv"
  "srv/PlanProfile.srv"
  "srv/PredictReactions.srv"
  "srv/Tare.srv"
  "srv/DriveCommand.srv"
  "srv/SetAxisLock.srv"
  "srv/StartRecording.srv"
  "srv/StopRecording.srv"
  "action/RunProfile.action"
  "action/RunExperiment.action"
  DEPENDENCIES std_msgs geometry_msgs trajectory_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
