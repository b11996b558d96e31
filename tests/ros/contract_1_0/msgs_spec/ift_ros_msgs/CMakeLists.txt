cmake_minimum_required(VERSION 3.20)
project(ift_ros_msgs NONE)
# C for the generated C code and Python extensions, C++ for the Fast DDS C typesupport and the C typesupport
# dispatch (both are .cpp sources).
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

# The 1.0 stage imports this package in rclpy over rmw_fastrtps_cpp, which reads a type through its C typesupport
# (rosidl_typesupport_c): it serialises with the Fast DDS C typesupport and builds the type's Fast DDS type object
# from the introspection C typesupport. Only the generators on that path run: the type descriptions (the type
# hashes), the C code, those two C typesupports, the C dispatch and the Python package; the C++ code and the C++
# typesupports (more than half the compile time) are not generated. Every generator found above registered itself
# in this list (ament_register_extension); rosidl_generate_interfaces runs the ones left in it, in its order.
list(FILTER AMENT_EXTENSIONS_rosidl_generate_idl_interfaces INCLUDE REGEX
  "^(rosidl_generator_type_description|rosidl_generator_c|rosidl_typesupport_fastrtps_c|rosidl_typesupport_introspection_c|rosidl_typesupport_c|rosidl_generator_py):")
# A unity build (CMake joins every 8 sources of a target into one translation unit): the Fast DDS, Python and NumPy
# headers are parsed once a batch, not once an interface.
set(CMAKE_UNITY_BUILD ON)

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

# The type description sources of a package each define the same static names: they are compiled one by one.
get_target_property(_c_sources ${PROJECT_NAME}__rosidl_generator_c SOURCES)
list(FILTER _c_sources INCLUDE REGEX "__description\\.c$")
set_source_files_properties(${_c_sources} PROPERTIES SKIP_UNITY_BUILD_INCLUSION ON)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
