cmake_minimum_required(VERSION 3.22)
project(impactsim VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(IMPACTSIM_BUILD_TESTS "Build the tests" ON)
option(IMPACTSIM_BUILD_BENCHMARKS "Build the benchmarks" ON)
# The libFuzzer targets of tests/fuzz and only what they link (no server or
# client executables, no tests, no benchmarks), everything instrumented for
# libFuzzer, ASan and UBSan, with assertions on (Eigen's bounds checks).
# Needs clang: CC=clang-14 CXX=clang++-14. The normal build replays the
# fuzz corpora under ctest instead.
option(IMPACTSIM_FUZZ "Build only the libFuzzer targets (needs clang)" OFF)

add_compile_options(-Wall -Wextra -Wpedantic)

set(IMPACTSIM_SUBDIR_SCOPE "")
if(IMPACTSIM_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "IMPACTSIM_FUZZ needs clang (CC=clang-14 CXX=clang++-14); "
                        "CMAKE_CXX_COMPILER is ${CMAKE_CXX_COMPILER_ID} ${CMAKE_CXX_COMPILER}")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined
                      -fno-omit-frame-pointer -g -UNDEBUG)
  add_link_options(-fsanitize=address,undefined)
  set(IMPACTSIM_SUBDIR_SCOPE EXCLUDE_FROM_ALL)  # built only as the fuzzers' dependencies
endif()

# impactsim-server and impactctl allocate with jemalloc (Debian's
# libjemalloc-dev): the server's protobuf messages are made on one thread
# and freed on another, and under glibc's malloc a 1000-point sweep through
# the server ran ~6 % slower (docs/benchmarks.md). In-process runs do not
# change (the step loop does not allocate). Off under the sanitizers, which
# bring their own allocator; -DIMPACTSIM_JEMALLOC=OFF for glibc's.
option(IMPACTSIM_JEMALLOC "Link impactsim-server and impactctl with jemalloc" ON)
set(IMPACTSIM_ALLOCATOR "")
if(IMPACTSIM_JEMALLOC AND NOT IMPACTSIM_FUZZ AND NOT CMAKE_CXX_FLAGS MATCHES "-fsanitize")
  find_library(IMPACTSIM_JEMALLOC_LIBRARY jemalloc)
  if(NOT IMPACTSIM_JEMALLOC_LIBRARY)
    message(FATAL_ERROR "jemalloc not found: apt-get install libjemalloc-dev (scripts/install-deps.sh does), "
                        "or configure with -DIMPACTSIM_JEMALLOC=OFF for glibc's malloc")
  endif()
  set(IMPACTSIM_ALLOCATOR ${IMPACTSIM_JEMALLOC_LIBRARY})
endif()

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(Protobuf REQUIRED)
find_package(yaml-cpp REQUIRED)
find_package(CLI11 REQUIRED)
find_package(Threads REQUIRED)
find_package(gRPC CONFIG REQUIRED)
find_package(CycloneDDS CONFIG REQUIRED)

add_subdirectory(core ${IMPACTSIM_SUBDIR_SCOPE})
add_subdirectory(proto ${IMPACTSIM_SUBDIR_SCOPE})
add_subdirectory(schema ${IMPACTSIM_SUBDIR_SCOPE})
add_subdirectory(dds ${IMPACTSIM_SUBDIR_SCOPE})
add_subdirectory(server ${IMPACTSIM_SUBDIR_SCOPE})
add_subdirectory(client ${IMPACTSIM_SUBDIR_SCOPE})

if(IMPACTSIM_FUZZ)
  add_subdirectory(tests/fuzz)
elseif(IMPACTSIM_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  add_subdirectory(tests)
endif()
