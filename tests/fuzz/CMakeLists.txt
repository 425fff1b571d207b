# libFuzzer targets (Debian's clang; configure with CXX=clang++ -DRSP_FUZZ=ON -DRSP_SANITIZE=ON).
# scripts/fuzz.sh runs each for a bounded time from its seed corpus in corpus/<target>/.
function(rsp_fuzzer name)
  add_executable(${name} ${name}.cc)
  target_link_libraries(${name} PRIVATE ${ARGN})
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  rsp_set_warnings(${name})
endfunction()

rsp_fuzzer(fuzz_sensor_messages rsp_api)
rsp_fuzzer(fuzz_config rsp_proto_conversion)
rsp_fuzzer(fuzz_player_frames rsp_player)
rsp_fuzzer(fuzz_writelog rsp_player)
rsp_fuzzer(fuzz_dataset_tables rsp_datasets)
rsp_fuzzer(fuzz_extractors rsp_core)
rsp_fuzzer(fuzz_snapshots rsp_session)
rsp_fuzzer(fuzz_map_files rsp_proto_conversion)
rsp_fuzzer(fuzz_journal rsp_storage)

add_executable(make_seeds make_seeds.cc)
target_link_libraries(make_seeds PRIVATE rsp_player rsp_proto_conversion rsp_session rsp_storage)
rsp_set_warnings(make_seeds)
