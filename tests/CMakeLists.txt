include(GoogleTest)

# One executable per test file, named after it. LABELS are ctest labels
# (tsan: run by scripts/tsan.sh under ThreadSanitizer).
function(impactsim_test name)
  cmake_parse_arguments(T "" "" "SOURCES;LIBS;LABELS" ${ARGN})
  add_executable(${name} ${T_SOURCES})
  target_link_libraries(${name} PRIVATE ${T_LIBS} GTest::gtest GTest::gtest_main)
  set(props TIMEOUT 300)
  if(T_LABELS)
    list(APPEND props LABELS "${T_LABELS}")
  endif()
  if("tsan" IN_LIST T_LABELS)
    set_property(GLOBAL APPEND PROPERTY IMPACTSIM_TSAN_TESTS ${name})
  endif()
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES ${props})
endfunction()

foreach(t arm chain_dynamics plant sincos impact impulse_floor trajectory root_finding null_space_terms torque_term impact_term damping_term floor_term box_qp
          kappa_bound controller preset validation sample_table result run_health simulator paper_scenario
          evaluate_state keyed_cache)
  impactsim_test(${t}_test SOURCES core/${t}_test.cpp LIBS impactsim_core LABELS tsan)
endforeach()

foreach(t document convert grid random_trials numbers pem)
  impactsim_test(${t}_test SOURCES schema/${t}_test.cpp LIBS impactsim_schema)
  target_include_directories(${t}_test PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
endforeach()
impactsim_test(live_state_test SOURCES dds/live_state_test.cpp LIBS impactsim_dds)
target_include_directories(live_state_test PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})

foreach(t report local_commands batch monte_carlo expect ci plot plot_script plot_batch)
  impactsim_test(${t}_test SOURCES client/${t}_test.cpp LIBS impactctl_lib)
  target_include_directories(${t}_test PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_definitions(${t}_test PRIVATE IMPACTSIM_EXAMPLES_DIR="${PROJECT_SOURCE_DIR}/examples")
endforeach()
# The SVG figures are checked with an XML parser.
find_package(EXPAT REQUIRED)
target_link_libraries(plot_test PRIVATE EXPAT::EXPAT)
target_link_libraries(ci_test PRIVATE yaml-cpp)
impactsim_test(text_out_test SOURCES client/text_out_test.cpp LIBS impactctl_lib)
impactsim_test(impactctl_test SOURCES client/impactctl_test.cpp)
target_include_directories(impactctl_test PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_definitions(impactctl_test PRIVATE
  IMPACTSIM_VERSION="${PROJECT_VERSION}"
  IMPACTCTL_PATH="$<TARGET_FILE:impactctl>"
  IMPACTSIM_EXAMPLES_DIR="${PROJECT_SOURCE_DIR}/examples")
add_dependencies(impactctl_test impactctl)

# Benchmarks: built with the tests, run by hand (numbers in BENCHMARKS.md).
if(IMPACTSIM_BUILD_BENCHMARKS)
  find_package(benchmark REQUIRED)
  add_executable(core_bench bench/core_bench.cpp)
  target_link_libraries(core_bench PRIVATE impactsim_core benchmark::benchmark)
  # DART (Debian's libdart-dev), when installed, as the benchmark's peer:
  # BM_DartPeer beside BM_ControlStepDof. Optional; nothing else uses it.
  find_package(DART 6.12 QUIET CONFIG COMPONENTS dart)
  if(DART_FOUND)
    target_sources(core_bench PRIVATE bench/dart_peer.cpp)
    target_link_libraries(core_bench PRIVATE dart)
    message(STATUS "core_bench: DART ${DART_VERSION} as the benchmark's peer")
  else()
    message(STATUS "core_bench: no DART peer (apt-get install libdart-dev to measure beside it)")
  endif()
  # NLopt (Debian's libnlopt-cxx-dev), when installed, beside the torque QP's
  # own solvers: BM_QpProjection, BM_BoxQp. Optional; nothing else uses it.
  find_package(NLopt QUIET CONFIG)
  if(NLopt_FOUND)
    target_sources(core_bench PRIVATE bench/qp_peer.cpp)
    target_link_libraries(core_bench PRIVATE NLopt::nlopt)
    message(STATUS "core_bench: NLopt ${NLopt_VERSION} beside the torque QP's solvers")
  else()
    message(STATUS "core_bench: no NLopt peer (apt-get install libnlopt-cxx-dev to measure beside it)")
  endif()
endif()

# Server: the job store and manager without gRPC, then the service through a
# real impactsim-server process.
impactsim_test(live_publisher_test SOURCES server/live_publisher_test.cpp LIBS impactsim_live)
# cpp-httplib's client (Debian's) as an independent peer of the view's own
# HTTP front; the server does not link it.
find_package(PkgConfig REQUIRED)
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
foreach(t live_hub http_front web_server)
  impactsim_test(${t}_test SOURCES server/${t}_test.cpp LIBS impactsim_web)
  target_include_directories(${t}_test PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
endforeach()
target_link_libraries(http_front_test PRIVATE PkgConfig::HTTPLIB)
target_link_libraries(web_server_test PRIVATE PkgConfig::HTTPLIB)
foreach(t log job_store running_marks sqlite_store sqlite_checkpoints result_files store_lock pg_store pg_queue request_checks sweep_planner job_observer store_writer job_manager job_manager_shared job_manager_queries job_manager_sweeps job_manager_retention watch_pump)
  impactsim_test(${t}_test SOURCES server/${t}_test.cpp LIBS impactsim_jobs LABELS tsan)
  target_include_directories(${t}_test PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
endforeach()
find_package(SQLite3 REQUIRED)  # the store is checked with PRAGMA integrity_check
impactsim_test(service_test SOURCES server/service_test.cpp LIBS impactsim_grpc impactsim_schema SQLite::SQLite3 PkgConfig::LIBPQ)
target_include_directories(service_test PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_definitions(service_test PRIVATE
  IMPACTSIM_SERVER_PATH="$<TARGET_FILE:impactsim-server>"
  IMPACTSIM_EXAMPLES_DIR="${PROJECT_SOURCE_DIR}/examples")
add_dependencies(service_test impactsim-server)
if(IMPACTSIM_ALLOCATOR)
  target_compile_definitions(service_test PRIVATE IMPACTSIM_WITH_JEMALLOC)  # the server's malloc_conf is tested
endif()
# Tests that start a real impactsim-server and run impactctl against it.
function(impactsim_process_test name)
  cmake_parse_arguments(T "" "" "SOURCES;LIBS" ${ARGN})
  impactsim_test(${name} SOURCES ${T_SOURCES} LIBS ${T_LIBS})
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_definitions(${name} PRIVATE
    IMPACTSIM_SERVER_PATH="$<TARGET_FILE:impactsim-server>"
    IMPACTCTL_PATH="$<TARGET_FILE:impactctl>"
    IMPACTSIM_EXAMPLES_DIR="${PROJECT_SOURCE_DIR}/examples")
  add_dependencies(${name} impactsim-server impactctl)
endfunction()
# remote_test also runs a stand-in gRPC server (RefusingServer).
impactsim_process_test(remote_test SOURCES client/remote_test.cpp LIBS impactsim_schema impactsim_grpc)
impactsim_test(remote_jobs_test SOURCES client/remote_jobs_test.cpp LIBS impactctl_remote)
foreach(t remote_batch grpc_client connection)
  impactsim_process_test(${t}_test SOURCES client/${t}_test.cpp LIBS impactsim_schema impactsim_grpc)
endforeach()
# grpc_client_test also builds Clients in-process (the shared channels).
target_link_libraries(grpc_client_test PRIVATE impactctl_remote)
# remote_batch_test also starts a PostgreSQL for a replica set.
target_link_libraries(remote_batch_test PRIVATE PkgConfig::LIBPQ impactctl_remote)
# Every preset through every path (simulate, run, compare, sweep, ci, plot).
impactsim_process_test(preset_paths_test SOURCES client/preset_paths_test.cpp LIBS impactsim_schema yaml-cpp)
# The live view in headless Chromium; its screenshot lands in artifacts/.
impactsim_process_test(browser_test SOURCES server/browser_test.cpp LIBS impactsim_schema)
target_compile_definitions(browser_test PRIVATE IMPACTSIM_ARTIFACTS_DIR="${CMAKE_BINARY_DIR}/artifacts")
if(IMPACTSIM_BUILD_BENCHMARKS)
  add_executable(load_bench bench/load_bench.cpp)
  target_link_libraries(load_bench PRIVATE impactsim_grpc impactsim_schema CLI11::CLI11 PkgConfig::LIBPQ)
  target_include_directories(load_bench PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_definitions(load_bench PRIVATE IMPACTSIM_SERVER_PATH="$<TARGET_FILE:impactsim-server>"
                                                IMPACTCTL_PATH="$<TARGET_FILE:impactctl>")
  add_dependencies(load_bench impactsim-server impactctl)
  add_executable(hostile_bench bench/hostile_bench.cpp)
  target_link_libraries(hostile_bench PRIVATE impactsim_grpc impactsim_schema CLI11::CLI11)
  target_include_directories(hostile_bench PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_definitions(hostile_bench PRIVATE IMPACTSIM_SERVER_PATH="$<TARGET_FILE:impactsim-server>")
  add_dependencies(hostile_bench impactsim-server)
endif()
impactsim_test(live_test SOURCES server/live_test.cpp LIBS impactsim_grpc impactsim_schema impactsim_dds yaml-cpp)
target_include_directories(live_test PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_definitions(live_test PRIVATE
  IMPACTSIM_SERVER_PATH="$<TARGET_FILE:impactsim-server>"
  IMPACTCTL_PATH="$<TARGET_FILE:impactctl>")
add_dependencies(live_test impactsim-server impactctl)
if(IMPACTSIM_BUILD_BENCHMARKS)
  add_executable(dds_bench bench/dds_bench.cpp)
  target_link_libraries(dds_bench PRIVATE impactsim_dds CLI11::CLI11)
endif()

impactsim_test(manifests_test SOURCES deploy/manifests_test.cpp LIBS yaml-cpp)
target_compile_definitions(manifests_test PRIVATE IMPACTSIM_DEPLOY_DIR="${PROJECT_SOURCE_DIR}/deploy"
  IMPACTSIM_SERVER_PATH="$<TARGET_FILE:impactsim-server>" IMPACTCTL_PATH="$<TARGET_FILE:impactctl>")
# It reads the libraries the two executables link (the container's runtime stage must have them).
add_dependencies(manifests_test impactsim-server impactctl)

# What scripts/tsan.sh builds: every test labelled tsan.
get_property(tsan_tests GLOBAL PROPERTY IMPACTSIM_TSAN_TESTS)
add_custom_target(tsan_tests DEPENDS ${tsan_tests})

# Fuzz targets, replayed over their seed corpus and crash reproducers.
add_subdirectory(fuzz)
