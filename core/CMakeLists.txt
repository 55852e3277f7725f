# impactsim_core: the physics and the controller. Eigen only.
add_library(impactsim_core
  src/arm.cpp
  src/impact.cpp
  src/trajectory.cpp
  src/controller.cpp
  src/simulate.cpp
)
target_include_directories(impactsim_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(impactsim_core PUBLIC Eigen3::Eigen)
target_compile_features(impactsim_core PUBLIC cxx_std_17)
