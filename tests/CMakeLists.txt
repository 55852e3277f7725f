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
