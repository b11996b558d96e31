cmake_minimum_required(VERSION 3.20)
project(ift_ros_msgs NONE)
# C for the generated C typesupport, C++ for the C++ typesupport.
enable_language(C CXX)

if(NOT CMAKE_C_STANDARD)
  set(CMAKE_C_STANDARD 99)
endif()
if(NOT CMAKE_CXX_STANDARD)
  set(CMAKE_CXX_STANDARD 17)
endif()

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(action_msgs REQUIRED)

# Every msg/*.msg, srv/*.srv and action/*.action is an interface: adding a file needs no edit here.
file(GLOB _msg_files RELATIVE "${CMAKE_CURRENT_SOURCE_DIR}" CONFIGURE_DEPENDS
  "${CMAKE_CURRENT_SOURCE_DIR}/msg/*.msg")
file(GLOB _srv_files RELATIVE "${CMAKE_CURRENT_SOURCE_DIR}" CONFIGURE_DEPENDS
  "${CMAKE_CURRENT_SOURCE_DIR}/srv/*.srv")
file(GLOB _action_files RELATIVE "${CMAKE_CURRENT_SOURCE_DIR}" CONFIGURE_DEPENDS
  "${CMAKE_CURRENT_SOURCE_DIR}/action/*.action")
list(SORT _msg_files)
list(SORT _srv_files)
list(SORT _action_files)
if(NOT _msg_files AND NOT _srv_files)
  message(FATAL_ERROR "ift_ros_msgs: no msg/*.msg or srv/*.srv found")
endif()

rosidl_generate_interfaces(${PROJECT_NAME}
  ${_msg_files}
  ${_srv_files}
  ${_action_files}
  DEPENDENCIES builtin_interfaces action_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
