# The document library: scenario files (YAML/JSON <-> proto <-> core,
# validation with field paths, sweep grids), locale-independent numbers, and
# the PEM files of the TLS flags. Folder = include prefix = namespace =
# library: schema/, impactsim/schema/, impactsim::schema, impactsim_schema.
add_library(impactsim_schema
  src/document.cpp
  src/convert.cpp
  src/grid.cpp
  src/random_trials.cpp
  src/numbers.cpp
  src/pem.cpp
)
target_include_directories(impactsim_schema PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(impactsim_schema PUBLIC impactsim_core impactsim_proto PRIVATE yaml-cpp)
