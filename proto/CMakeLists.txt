# The wire and file schema (.proto) and the library that converts it to and
# from core structs. No gRPC here: the server adds its service on top.
set(IMPACTSIM_PROTOS
  ${CMAKE_CURRENT_SOURCE_DIR}/impactsim/v1/scenario.proto
  ${CMAKE_CURRENT_SOURCE_DIR}/impactsim/v1/result.proto
  ${CMAKE_CURRENT_SOURCE_DIR}/impactsim/v1/ci_suite.proto
)
add_library(impactsim_proto ${IMPACTSIM_PROTOS})
protobuf_generate(TARGET impactsim_proto LANGUAGE cpp
  IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR}
  PROTOC_OUT_DIR ${CMAKE_CURRENT_BINARY_DIR})
target_include_directories(impactsim_proto PUBLIC ${CMAKE_CURRENT_BINARY_DIR})
target_link_libraries(impactsim_proto PUBLIC protobuf::libprotobuf)
target_compile_options(impactsim_proto PRIVATE -Wno-pedantic)

add_library(impactsim_schema
  src/document.cpp
  src/convert.cpp
  src/grid.cpp
)
target_include_directories(impactsim_schema PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(impactsim_schema PUBLIC impactsim_core impactsim_proto PRIVATE yaml-cpp)

# The service: messages (impactsim_service_proto, protobuf only) and the gRPC
# stubs (impactsim_grpc), kept apart so that only the server and the client's
# remote commands see gRPC headers.
add_library(impactsim_service_proto ${CMAKE_CURRENT_SOURCE_DIR}/impactsim/v1/service.proto)
protobuf_generate(TARGET impactsim_service_proto LANGUAGE cpp
  IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR}
  PROTOC_OUT_DIR ${CMAKE_CURRENT_BINARY_DIR})
target_link_libraries(impactsim_service_proto PUBLIC impactsim_proto)
target_compile_options(impactsim_service_proto PRIVATE -Wno-pedantic)

add_library(impactsim_grpc
  ${CMAKE_CURRENT_SOURCE_DIR}/impactsim/v1/service.proto
  ${CMAKE_CURRENT_SOURCE_DIR}/grpc/health/v1/health.proto)
# health.proto's messages live here too (service.proto's are in impactsim_service_proto).
protobuf_generate(TARGET impactsim_grpc LANGUAGE cpp
  PROTOS ${CMAKE_CURRENT_SOURCE_DIR}/grpc/health/v1/health.proto
  IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR}
  PROTOC_OUT_DIR ${CMAKE_CURRENT_BINARY_DIR})
protobuf_generate(TARGET impactsim_grpc LANGUAGE grpc
  GENERATE_EXTENSIONS .grpc.pb.h .grpc.pb.cc
  PLUGIN "protoc-gen-grpc=$<TARGET_FILE:gRPC::grpc_cpp_plugin>"
  IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR}
  PROTOC_OUT_DIR ${CMAKE_CURRENT_BINARY_DIR})
target_link_libraries(impactsim_grpc PUBLIC impactsim_service_proto gRPC::grpc++)
target_compile_options(impactsim_grpc PRIVATE -Wno-pedantic)

# Live state over Cyclone DDS: the IDL types (idlc output linked PRIVATE into
# this one library) and the publisher/subscriber used by server and client.
idlc_generate(TARGET impactsim_dds_types
  FILES ${CMAKE_CURRENT_SOURCE_DIR}/dds/impactsim_live.idl ${CMAKE_CURRENT_SOURCE_DIR}/dds/ros2_joint_state.idl)
# The loopback configuration, compiled in from deploy/ (one source of truth).
file(READ ${PROJECT_SOURCE_DIR}/deploy/dds/cyclonedds-loopback.xml IMPACTSIM_LOOPBACK_XML)
file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/loopback_config.h.in
  "// Generated from deploy/dds/cyclonedds-loopback.xml by CMake.\n"
  "#pragma once\nstatic const char* const kLoopbackConfigXml = R\"impactsim_xml(@IMPACTSIM_LOOPBACK_XML@)impactsim_xml\";\n")
configure_file(${CMAKE_CURRENT_BINARY_DIR}/loopback_config.h.in ${CMAKE_CURRENT_BINARY_DIR}/loopback_config.h @ONLY)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/deploy/dds/cyclonedds-loopback.xml)

add_library(impactsim_dds src/live_state.cpp)
target_include_directories(impactsim_dds PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
  PRIVATE ${CMAKE_CURRENT_BINARY_DIR})
target_link_libraries(impactsim_dds PUBLIC impactsim_schema impactsim_service_proto
  PRIVATE impactsim_dds_types CycloneDDS::ddsc)
