include(GoogleTest)

# One executable per test file, named after it.
function(impactsim_test name)
  cmake_parse_arguments(T "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${T_SOURCES})
  target_link_libraries(${name} PRIVATE ${T_LIBS} GTest::gtest GTest::gtest_main)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300)
endfunction()

foreach(t arm impact trajectory controller root_finding simulate)
  impactsim_test(${t}_test SOURCES core/${t}_test.cpp LIBS impactsim_core)
endforeach()

foreach(t document convert grid)
  impactsim_test(${t}_test SOURCES proto/${t}_test.cpp LIBS impactsim_schema)
endforeach()

foreach(t report local_commands batch)
  impactsim_test(${t}_test SOURCES client/${t}_test.cpp LIBS impactctl_lib)
  target_include_directories(${t}_test PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_definitions(${t}_test PRIVATE IMPACTSIM_EXAMPLES_DIR="${PROJECT_SOURCE_DIR}/examples")
endforeach()
impactsim_test(impactctl_test SOURCES client/impactctl_test.cpp)
target_include_directories(impactctl_test PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_definitions(impactctl_test PRIVATE
  IMPACTCTL_PATH="$<TARGET_FILE:impactctl>"
  IMPACTSIM_EXAMPLES_DIR="${PROJECT_SOURCE_DIR}/examples")
add_dependencies(impactctl_test impactctl)

# Benchmarks: built with the tests, run by hand (numbers in BENCHMARKS.md).
if(IMPACTSIM_BUILD_BENCHMARKS)
  find_package(benchmark REQUIRED)
  add_executable(core_bench bench/core_bench.cpp)
  target_link_libraries(core_bench PRIVATE impactsim_core benchmark::benchmark)
endif()
