# impactctl: thin client. No physics here; it calls core through the schema.
add_library(impactctl_lib
  src/report.cpp
  src/local_commands.cpp
  src/batch.cpp
  src/monte_carlo.cpp
  src/expect.cpp
  src/ci.cpp
  src/plot.cpp
  src/plot_script.cpp
  src/plot_batch.cpp
)
target_include_directories(impactctl_lib PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(impactctl_lib PUBLIC impactsim_schema PRIVATE yaml-cpp)

# The commands that talk to a server: the only client code that sees gRPC.
add_library(impactctl_remote src/connection.cpp src/grpc_client.cpp src/remote_jobs.cpp src/remote.cpp src/remote_batch.cpp)
target_link_libraries(impactctl_remote PUBLIC impactctl_lib impactsim_grpc)

# impactctl watch: the DDS subscriber.
add_library(impactctl_watch src/watch.cpp)
target_include_directories(impactctl_watch PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(impactctl_watch PUBLIC impactsim_dds impactctl_lib)

add_executable(impactctl src/main.cpp)
target_link_libraries(impactctl PRIVATE impactctl_remote impactctl_watch CLI11::CLI11 ${IMPACTSIM_ALLOCATOR})
# impactctl --version: the project's version.
target_compile_definitions(impactctl PRIVATE IMPACTSIM_VERSION="${PROJECT_VERSION}")
