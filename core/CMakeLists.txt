# impactsim_core: the physics and the controller. Eigen only. One component
# per file: the arm, the impact model, trajectories; the controller, its
# null-space terms (one kernel each) and presets; the scenario's validation,
# the sample table, the simulator, the paper's scenario and state evaluation.
add_library(impactsim_core
  src/arm.cpp
  src/chain_dynamics.cpp
  src/impact.cpp
  src/impulse_floor.cpp
  src/trajectory.cpp
  src/null_space_terms.cpp
  src/torque_term.cpp
  src/impact_term.cpp
  src/damping_term.cpp
  src/floor_term.cpp
  src/box_qp.cpp
  src/kappa_bound.cpp
  src/controller.cpp
  src/preset.cpp
  src/validation.cpp
  src/sample_table.cpp
  src/warning.cpp
  src/result.cpp
  src/run_health.cpp
  src/simulator.cpp
  src/paper_scenario.cpp
  src/evaluate_state.cpp
)
target_include_directories(impactsim_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(impactsim_core PUBLIC Eigen3::Eigen)
target_compile_features(impactsim_core PUBLIC cxx_std_17)
