# Benchmarks: not tests; they print tables.
add_executable(load_bench load_bench.cc)
target_link_libraries(load_bench PRIVATE rsp_client)
target_compile_definitions(load_bench PRIVATE RSP_SERVER_PATH="$<TARGET_FILE:rsp-server>")
rsp_set_warnings(load_bench)

add_executable(filter_scaling_bench filter_scaling_bench.cc)
target_link_libraries(filter_scaling_bench PRIVATE rsp_core)
rsp_set_warnings(filter_scaling_bench)
