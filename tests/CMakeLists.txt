# Cross-module tests: simulated worlds through the whole pipeline.
add_executable(rsp_simulation_tests simulation_test.cc)
target_link_libraries(rsp_simulation_tests PRIVATE rsp_core GTest::gtest_main)
rsp_set_warnings(rsp_simulation_tests)
gtest_discover_tests(rsp_simulation_tests DISCOVERY_TIMEOUT 60)
