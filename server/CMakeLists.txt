# impactsim-server: gRPC service, job manager, job store (SQLite or PostgreSQL). Thin: the
# physics is core's.
find_package(SQLite3 REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(LIBPQ REQUIRED IMPORTED_TARGET GLOBAL libpq)

# No gRPC in these two: the job manager and the store are tested without it.
add_library(impactsim_jobs
  src/log.cpp
  src/job_store.cpp
  src/running_marks.cpp
  src/sqlite_store.cpp
  src/sqlite_checkpoints.cpp
  src/result_files.cpp
  src/store_lock.cpp
  src/pg_store.cpp
  src/pg_queue.cpp
  src/request_checks.cpp
  src/sweep_planner.cpp
  src/job_observer.cpp
  src/store_writer.cpp
  src/job_manager.cpp
  src/job_manager_shared.cpp
  src/job_manager_queries.cpp
  src/job_manager_sweeps.cpp
  src/job_manager_retention.cpp
  src/watch_pump.cpp
)
target_include_directories(impactsim_jobs PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(impactsim_jobs PUBLIC impactsim_schema impactsim_service_proto SQLite::SQLite3 PkgConfig::LIBPQ Threads::Threads)

# The DDS side: a JobListener that publishes live state.
add_library(impactsim_live src/live_publisher.cpp)
target_link_libraries(impactsim_live PUBLIC impactsim_jobs impactsim_dds)

# The live view in the browser (--http): an HTTP/1.1 front of our own
# (http_front.cpp, TLS through OpenSSL) serving server/web/, compiled in.
find_package(OpenSSL REQUIRED)
set(web_assets ${CMAKE_CURRENT_BINARY_DIR}/web_assets.cpp)
add_custom_command(
  OUTPUT ${web_assets}
  COMMAND ${CMAKE_COMMAND} -DSRC=${CMAKE_CURRENT_SOURCE_DIR}/web -DOUT=${web_assets}
          -P ${CMAKE_CURRENT_SOURCE_DIR}/web/embed.cmake
  DEPENDS web/index.html web/app.js web/embed.cmake
  COMMENT "Embedding the web view")
add_library(impactsim_web src/live_hub.cpp src/http_front.cpp src/web_server.cpp ${web_assets})
target_link_libraries(impactsim_web PUBLIC impactsim_live OpenSSL::SSL)

add_library(impactsim_service src/service.cpp)
target_link_libraries(impactsim_service PUBLIC impactsim_jobs impactsim_grpc)

add_executable(impactsim-server src/main.cpp)
target_link_libraries(impactsim-server PRIVATE impactsim_service impactsim_web gRPC::grpc++_reflection CLI11::CLI11 ${IMPACTSIM_ALLOCATOR})
if(IMPACTSIM_ALLOCATOR)
  target_compile_definitions(impactsim-server PRIVATE IMPACTSIM_WITH_JEMALLOC)  # its malloc_conf (main.cpp)
endif()
