# Fuzz targets: <name>_fuzz.cpp defines LLVMFuzzerTestOneInput, its seeds are
# in corpus/<name>/ and the inputs of every crash it found (fixed since) in
# regressions/<name>/.
# - IMPACTSIM_FUZZ=ON (clang): <name>_fuzz, a libFuzzer binary
#   (tests/fuzz/run.sh runs them for a bounded time).
# - Otherwise: <name>_fuzz_replay (replay_main.cpp as the driver), a ctest
#   test that feeds it every seed and every reproducer.
set(scenario_fuzz_libs impactsim_schema)
set(request_fuzz_libs impactsim_jobs)

foreach(name scenario request)
  if(IMPACTSIM_FUZZ)
    set(target ${name}_fuzz)
    add_executable(${target} ${name}_fuzz.cpp)
    target_link_options(${target} PRIVATE -fsanitize=fuzzer)
  else()
    set(target ${name}_fuzz_replay)
    add_executable(${target} ${name}_fuzz.cpp replay_main.cpp)
    add_test(NAME fuzz_replay_${name}
             COMMAND ${target} ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${name}
                     ${CMAKE_CURRENT_SOURCE_DIR}/regressions/${name})
    set_tests_properties(fuzz_replay_${name} PROPERTIES TIMEOUT 300)
  endif()
  target_link_libraries(${target} PRIVATE ${${name}_fuzz_libs})
  target_include_directories(${target} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
endforeach()

if(NOT IMPACTSIM_FUZZ)
  # Writes the seed corpora (run by hand when the examples or the messages
  # change: fuzz_make_seeds tests/fuzz/corpus).
  add_executable(fuzz_make_seeds EXCLUDE_FROM_ALL make_seeds.cpp)
  target_link_libraries(fuzz_make_seeds PRIVATE impactsim_schema impactsim_service_proto)
  target_compile_definitions(fuzz_make_seeds PRIVATE
    IMPACTSIM_EXAMPLES_DIR="${PROJECT_SOURCE_DIR}/examples")
endif()
