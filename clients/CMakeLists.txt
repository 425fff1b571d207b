# rsp_client: the client side of rsp.v1 (sessions, resuming sensor streams, watching).
add_library(rsp_client lib/rsp_client.cc lib/channel_security.cc lib/child_process.cc
  lib/link_emulator.cc lib/local_server.cc)
target_link_libraries(rsp_client PUBLIC rsp_proto_conversion rsp_health_proto Boost::headers)
rsp_set_warnings(rsp_client)

add_executable(rsp-watch watch/rsp_watch_main.cc)
target_link_libraries(rsp-watch PRIVATE rsp_client)
rsp_set_warnings(rsp-watch)

# Dataset readers and scoring: recorded robots for the service (../shared/datasets).
add_library(rsp_datasets
  datasets/dataset.cc
  datasets/dataset_scoring.cc
  datasets/mrclam.cc
  datasets/simulated_team.cc
  datasets/victoria_park.cc
)
target_link_libraries(rsp_datasets PUBLIC rsp_core rsp_proto_conversion)
rsp_set_warnings(rsp_datasets)

add_subdirectory(eval)
add_subdirectory(player)

add_executable(rsp-health health/rsp_health_main.cc)
target_link_libraries(rsp-health PRIVATE rsp_client)
target_include_directories(rsp-health PRIVATE ${PROJECT_SOURCE_DIR})
rsp_set_warnings(rsp-health)

# Map files (proto/map_file.h) in other formats, and the rsp-map tool.
add_library(rsp_map_formats map/map_formats.cc)
target_link_libraries(rsp_map_formats PUBLIC rsp_proto)
target_include_directories(rsp_map_formats PUBLIC ${PROJECT_SOURCE_DIR})
rsp_set_warnings(rsp_map_formats)
add_executable(rsp-map map/rsp_map_main.cc)
target_link_libraries(rsp-map PRIVATE rsp_map_formats rsp_client)
rsp_set_warnings(rsp-map)
add_executable(rsp_map_tests map/map_formats_test.cc)
target_link_libraries(rsp_map_tests PRIVATE rsp_map_formats GTest::gtest_main)
rsp_set_warnings(rsp_map_tests)
gtest_discover_tests(rsp_map_tests DISCOVERY_TIMEOUT 60)

add_subdirectory(web)
