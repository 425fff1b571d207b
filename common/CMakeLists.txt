# What the server and the clients share that is not about the API: record framing, text files,
# command lines (CLI11, header only), transport security checks, and the HTTP server.
add_library(rsp_common framing.cc job_thread.cc text_file.cc)
target_link_libraries(rsp_common PUBLIC rsp_core Threads::Threads)
rsp_set_warnings(rsp_common)

# HTTP/1.1 on Boost.Beast: rsp-server's /metrics and rsp-web.
add_library(rsp_http http/http_server.cc http/busy_refusals.cc)
target_link_libraries(rsp_http PUBLIC rsp_core Boost::headers Threads::Threads)
rsp_set_warnings(rsp_http)
add_executable(rsp_http_tests http/http_server_test.cc)
target_link_libraries(rsp_http_tests PRIVATE rsp_http rsp_test_support GTest::gtest_main)
rsp_set_warnings(rsp_http_tests)
gtest_discover_tests(rsp_http_tests DISCOVERY_TIMEOUT 60)
