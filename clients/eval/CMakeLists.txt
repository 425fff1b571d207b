# rsp-eval: runs an experiment (in process or through rsp-server) and prints the paper's
# accuracy/timing table.
# The shipped config files, built in: rsp-eval's dataset defaults are exactly configs/*.textproto.
set(embedded_configs victoria_park mrclam pioneer_hokuyo)
set(embedded_source "${CMAKE_CURRENT_BINARY_DIR}/embedded_configs.cc")
set(embedded_text "#include \"clients/eval/dataset_command.h\"\nnamespace rsp::clients {\n")
string(APPEND embedded_text "std::string EmbeddedConfig(const std::string& name) {\n")
foreach(config ${embedded_configs})
  set(path "${PROJECT_SOURCE_DIR}/configs/${config}.textproto")
  set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS "${path}")
  file(READ "${path}" text)
  string(APPEND embedded_text "  if (name == \"${config}\") return R\"rspconfig(${text})rspconfig\";\n")
endforeach()
string(APPEND embedded_text "  return {};\n}\n}  // namespace rsp::clients\n")
file(GENERATE OUTPUT "${embedded_source}" CONTENT "${embedded_text}")

add_library(rsp_eval_lib
  dataset_command.cc
  dataset_experiment.cc
  dataset_run_report.cc
  eval_command.cc
  eval_report.cc
  extraction_score.cc
  remote_experiment.cc
  "${embedded_source}"
)
target_link_libraries(rsp_eval_lib PUBLIC rsp_core rsp_client rsp_datasets rsp_map_formats)
target_compile_definitions(rsp_eval_lib PRIVATE
  RSP_PLOT_SCRIPT="${PROJECT_SOURCE_DIR}/scripts/plot_dataset.py")
rsp_set_warnings(rsp_eval_lib)

add_executable(rsp-eval rsp_eval_main.cc)
target_link_libraries(rsp-eval PRIVATE rsp_eval_lib)
rsp_set_warnings(rsp-eval)

add_executable(rsp_eval_tests eval_command_test.cc)
target_link_libraries(rsp_eval_tests PRIVATE rsp_eval_lib GTest::gtest_main)
rsp_set_warnings(rsp_eval_tests)
gtest_discover_tests(rsp_eval_tests DISCOVERY_TIMEOUT 60)
