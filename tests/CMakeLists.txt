# Cross-module tests: simulated worlds through the whole pipeline.
add_executable(rsp_simulation_tests simulation_test.cc)
target_link_libraries(rsp_simulation_tests PRIVATE rsp_core GTest::gtest_main)
rsp_set_warnings(rsp_simulation_tests)
gtest_discover_tests(rsp_simulation_tests DISCOVERY_TIMEOUT 60)

# The server end to end: real gRPC on loopback, port 0.
add_executable(rsp_server_e2e_tests server_e2e_test.cc map_e2e_test.cc team_e2e_test.cc
  batch_e2e_test.cc)
target_link_libraries(rsp_server_e2e_tests PRIVATE rsp_eval_lib rsp_api rsp_client rsp_test_support
  GTest::gtest_main)
target_compile_definitions(rsp_server_e2e_tests PRIVATE RSP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
rsp_set_warnings(rsp_server_e2e_tests)
gtest_discover_tests(rsp_server_e2e_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300)

# Security through real TLS on loopback (certificates from scripts/make-certs.sh).
add_executable(rsp_security_tests security_test.cc)
target_link_libraries(rsp_security_tests PRIVATE rsp_api rsp_client rsp_web rsp_test_support
  rsp_health_proto GTest::gtest_main)
target_compile_definitions(rsp_security_tests PRIVATE RSP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
rsp_set_warnings(rsp_security_tests)
gtest_discover_tests(rsp_security_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300)

# The Player bridge end to end: simulated Player robot -> bridge -> rsp-server.
add_executable(rsp_bridge_e2e_tests bridge_e2e_test.cc)
target_link_libraries(rsp_bridge_e2e_tests PRIVATE rsp_bridge rsp_api GTest::gtest_main)
target_compile_definitions(rsp_bridge_e2e_tests PRIVATE RSP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
rsp_set_warnings(rsp_bridge_e2e_tests)
gtest_discover_tests(rsp_bridge_e2e_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300)

# Real datasets from ../shared through a real server: short slices, with regression bounds.
add_executable(rsp_dataset_tests dataset_test.cc)
target_link_libraries(rsp_dataset_tests PRIVATE rsp_eval_lib rsp_api GTest::gtest_main)
target_compile_definitions(rsp_dataset_tests PRIVATE RSP_SHARED_DIR="${RSP_SHARED_DIR}"
  RSP_SERVER_BINARY="$<TARGET_FILE:rsp-server>" RSP_EVAL_BINARY="$<TARGET_FILE:rsp-eval>")
add_dependencies(rsp_dataset_tests rsp-server rsp-eval)
rsp_set_warnings(rsp_dataset_tests)
gtest_discover_tests(rsp_dataset_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300)

# Programs the tests start and own (servers, nginx).
add_library(rsp_test_support
  support/child_process.cc
  support/headless_chromium.cc
  support/http_client.cc
)
target_include_directories(rsp_test_support PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(rsp_test_support PUBLIC rsp_client rsp_http OpenSSL::Crypto Threads::Threads)
add_executable(rsp_screenshot support/screenshot_main.cc)  # The README's viewer pictures.
target_link_libraries(rsp_screenshot PRIVATE rsp_test_support)
rsp_set_warnings(rsp_screenshot)
rsp_set_warnings(rsp_test_support)

# Scale-out: rsp-server processes behind nginx's gRPC proxy (docker/gateway).
add_executable(rsp_gateway_tests gateway_test.cc)
target_link_libraries(rsp_gateway_tests PRIVATE rsp_eval_lib rsp_api rsp_client rsp_security
  rsp_test_support GTest::gtest_main)
target_compile_definitions(rsp_gateway_tests PRIVATE RSP_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  RSP_SERVER_BINARY="$<TARGET_FILE:rsp-server>")
add_dependencies(rsp_gateway_tests rsp-server)
rsp_set_warnings(rsp_gateway_tests)
gtest_discover_tests(rsp_gateway_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300)

# The Kubernetes manifests, the compose file and the Dockerfile checked against each other.
add_test(NAME deploy_files COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/deploy_files_test.py)

# Durable sessions: a real rsp-server killed and restarted on its data directory.
add_executable(rsp_durability_tests durability_test.cc)
target_link_libraries(rsp_durability_tests PRIVATE rsp_client rsp_test_support GTest::gtest_main)
target_compile_definitions(rsp_durability_tests PRIVATE
  RSP_SERVER_BINARY="$<TARGET_FILE:rsp-server>" RSP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(rsp_durability_tests rsp-server)
rsp_set_warnings(rsp_durability_tests)
gtest_discover_tests(rsp_durability_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300)

# Fault injection: the real programs as processes, killed, silenced and cut (tests/fault_test.cc).
add_executable(rsp_fault_tests fault_test.cc)
target_link_libraries(rsp_fault_tests PRIVATE rsp_client rsp_test_support GTest::gtest_main)
target_compile_definitions(rsp_fault_tests PRIVATE RSP_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  RSP_SERVER_BINARY="$<TARGET_FILE:rsp-server>"
  RSP_BRIDGE_BINARY="$<TARGET_FILE:rsp-player-bridge>"
  RSP_PLAYER_SIM_BINARY="$<TARGET_FILE:rsp-player-sim>")
add_dependencies(rsp_fault_tests rsp-server rsp-player-bridge rsp-player-sim)
rsp_set_warnings(rsp_fault_tests)
gtest_discover_tests(rsp_fault_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300)

# The web viewer (rsp-web) and /metrics over real HTTP; the page in headless chromium.
add_executable(rsp_web_e2e_tests web_e2e_test.cc)
target_link_libraries(rsp_web_e2e_tests PRIVATE rsp_web rsp_bridge rsp_api rsp_test_support
  GTest::gtest_main)
target_compile_definitions(rsp_web_e2e_tests PRIVATE RSP_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  RSP_SCREENSHOT_DIR="${CMAKE_BINARY_DIR}/screenshots" RSP_MAP_BINARY="$<TARGET_FILE:rsp-map>")
add_dependencies(rsp_web_e2e_tests rsp-map)
rsp_set_warnings(rsp_web_e2e_tests)
gtest_discover_tests(rsp_web_e2e_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300)

# The README and docs/: links, commands, line lengths (tests/docs_test.py).
add_test(NAME docs COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/docs_test.py
  ${CMAKE_BINARY_DIR})
