# Benchmarks: not tests; they print tables.
add_executable(load_bench load_bench.cc)
target_link_libraries(load_bench PRIVATE rsp_client)
target_compile_definitions(load_bench PRIVATE RSP_SERVER_PATH="$<TARGET_FILE:rsp-server>"
  RSP_MAKE_CERTS="${PROJECT_SOURCE_DIR}/scripts/make-certs.sh")
rsp_set_warnings(load_bench)

add_executable(case_study_two_bench case_study_two_bench.cc)
target_link_libraries(case_study_two_bench PRIVATE rsp_session)
rsp_set_warnings(case_study_two_bench)

add_executable(compressed_ekf_bench compressed_ekf_bench.cc)
target_link_libraries(compressed_ekf_bench PRIVATE rsp_session)
rsp_set_warnings(compressed_ekf_bench)

# Side by side with MRPT, when Debian's libmrpt-slam-dev is installed (./scripts/setup.sh --mrpt).
find_package(mrpt-slam CONFIG QUIET)
if(mrpt-slam_FOUND)
  add_executable(mrpt_compare_bench mrpt_compare_bench.cc)
  target_link_libraries(mrpt_compare_bench PRIVATE rsp_core mrpt::slam)
  rsp_set_warnings(mrpt_compare_bench)
  message(STATUS "MRPT found: building bench/mrpt_compare_bench")
endif()

add_executable(ekf_bound_bench ekf_bound_bench.cc)
target_link_libraries(ekf_bound_bench PRIVATE rsp_core)
rsp_set_warnings(ekf_bound_bench)

add_executable(service_cost_bench service_cost_bench.cc)
target_link_libraries(service_cost_bench PRIVATE rsp_client rsp_api)
rsp_set_warnings(service_cost_bench)

# Soak (scripts/soak.sh): bounded in time, not in CI.
add_executable(soak soak.cc)
target_link_libraries(soak PRIVATE rsp_client)
target_compile_definitions(soak PRIVATE RSP_SERVER_PATH="$<TARGET_FILE:rsp-server>")
add_dependencies(soak rsp-server)
rsp_set_warnings(soak)

# Durable sessions: restore time and stored bytes of a long session (not in CI).
add_executable(recovery_bench recovery_bench.cc)
target_link_libraries(recovery_bench PRIVATE rsp_client)
target_compile_definitions(recovery_bench PRIVATE RSP_SERVER_PATH="$<TARGET_FILE:rsp-server>")
add_dependencies(recovery_bench rsp-server)
rsp_set_warnings(recovery_bench)

add_executable(smoother_bench smoother_bench.cc)
target_link_libraries(smoother_bench PRIVATE rsp_datasets rsp_proto_conversion)
rsp_set_warnings(smoother_bench)

# The revisit recogniser's cost per scan against map size (Google Benchmark: libbenchmark-dev,
# installed by ./scripts/setup.sh, not by its --build-only image stage).
find_package(benchmark QUIET)
if(benchmark_FOUND)
  add_executable(revisit_bench revisit_bench.cc)
  target_link_libraries(revisit_bench PRIVATE rsp_core benchmark::benchmark)
  rsp_set_warnings(revisit_bench)
else()
  message(STATUS "Google Benchmark not found: bench/revisit_bench is not built")
endif()

add_executable(mpf_diagnosis mpf_diagnosis.cc)
target_link_libraries(mpf_diagnosis PRIVATE rsp_datasets rsp_proto_conversion)
rsp_set_warnings(mpf_diagnosis)

add_executable(mrclam_team mrclam_team.cc)
target_link_libraries(mrclam_team PRIVATE rsp_datasets rsp_proto_conversion)
rsp_set_warnings(mrclam_team)
