# rsp_player: the Player 2.x/3.x wire protocol (XDR, header, position2d/laser payloads).
# Groundwork for rsp-player-bridge and the Player-protocol test server (issue 4).
add_library(rsp_player player_log.cc player_messages.cc xdr.cc)
target_link_libraries(rsp_player PUBLIC rsp_core)
rsp_set_warnings(rsp_player)

add_executable(rsp_player_tests player_log_test.cc player_messages_test.cc)
target_link_libraries(rsp_player_tests PRIVATE rsp_player GTest::gtest_main)
rsp_set_warnings(rsp_player_tests)
gtest_discover_tests(rsp_player_tests DISCOVERY_TIMEOUT 60)
