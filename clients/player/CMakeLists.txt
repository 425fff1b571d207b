# rsp_player: the Player 2.x/3.x protocol (XDR, messages, writelog files), a blocking Player
# client and a Player-protocol simulated robot server; Boost.Asio, no gRPC.
add_library(rsp_player
  data_gaps.cc
  player_client.cc
  player_log.cc
  player_messages.cc
  player_sim_server.cc
  xdr.cc
)
target_link_libraries(rsp_player PUBLIC rsp_core Boost::headers Threads::Threads)
rsp_set_warnings(rsp_player)

# The bridge: Player in, rsp-server out.
add_library(rsp_bridge bridge.cc stream_pump.cc)
target_link_libraries(rsp_bridge PUBLIC rsp_player rsp_client spdlog::spdlog)
rsp_set_warnings(rsp_bridge)

add_executable(rsp-player-sim rsp_player_sim_main.cc)
target_link_libraries(rsp-player-sim PRIVATE rsp_player)
rsp_set_warnings(rsp-player-sim)

add_executable(rsp-player-bridge rsp_player_bridge_main.cc)
target_link_libraries(rsp-player-bridge PRIVATE rsp_bridge)
rsp_set_warnings(rsp-player-bridge)

add_executable(rsp_player_tests data_gaps_test.cc player_log_test.cc player_messages_test.cc)
target_link_libraries(rsp_player_tests PRIVATE rsp_player GTest::gtest_main)
rsp_set_warnings(rsp_player_tests)
gtest_discover_tests(rsp_player_tests DISCOVERY_TIMEOUT 60)
