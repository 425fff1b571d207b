# rsp-eval: runs an experiment (in process or through rsp-server) and prints the paper's
# accuracy/timing table.
add_library(rsp_eval_lib
  eval_command.cc
  eval_report.cc
  remote_experiment.cc
)
target_link_libraries(rsp_eval_lib PUBLIC rsp_core rsp_client)
rsp_set_warnings(rsp_eval_lib)

add_executable(rsp-eval rsp_eval_main.cc)
target_link_libraries(rsp-eval PRIVATE rsp_eval_lib)
rsp_set_warnings(rsp-eval)

add_executable(rsp_eval_tests eval_command_test.cc)
target_link_libraries(rsp_eval_tests PRIVATE rsp_eval_lib GTest::gtest_main)
rsp_set_warnings(rsp_eval_tests)
gtest_discover_tests(rsp_eval_tests DISCOVERY_TIMEOUT 60)
