# impactctl: thin client. No physics here; it calls core through the schema.
add_library(impactctl_lib
  src/report.cpp
  src/local_commands.cpp
  src/batch.cpp
)
target_include_directories(impactctl_lib PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(impactctl_lib PUBLIC impactsim_schema)

add_executable(impactctl src/main.cpp)
target_link_libraries(impactctl PRIVATE impactctl_lib CLI11::CLI11)
