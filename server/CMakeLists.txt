# Session machinery without gRPC: runs (and is tested) under ThreadSanitizer.
add_library(rsp_session
  session/session.cc
  session/session_team.cc
  session/session_publishing.cc
  session/worker_pool.cc
  session/session_state.cc
  session/session_registry.cc
  session/stream_progress.cc
  session/stream_sequences.cc
  session/update_queue.cc
  session/trajectory_codec.cc
)
target_link_libraries(rsp_session PUBLIC rsp_core spdlog::spdlog Threads::Threads)
rsp_set_warnings(rsp_session)

add_executable(rsp_session_tests
  session/session_registry_test.cc
  session/session_test.cc
  session/stream_progress_test.cc
  session/stream_sequences_test.cc
  session/update_queue_test.cc
  session/time_collator_test.cc
  session/session_team_test.cc
  session/worker_pool_test.cc
  session/trajectory_codec_test.cc
)
target_link_libraries(rsp_session_tests PRIVATE rsp_session GTest::gtest_main)
rsp_set_warnings(rsp_session_tests)
gtest_discover_tests(rsp_session_tests DISCOVERY_TIMEOUT 60)

if(NOT RSP_SESSION_ONLY)
  # --data-dir: sessions' journals and snapshots in files.
  add_library(rsp_storage
    storage/data_directory.cc
    storage/quarantine.cc
    storage/group_commit.cc
    storage/journal_file.cc
    storage/compression.cc
  )
  target_link_libraries(rsp_storage PUBLIC rsp_session rsp_storage_proto rsp_proto_conversion
                                           zstd::libzstd_shared)
  rsp_set_warnings(rsp_storage)

  add_executable(rsp_storage_tests
    storage/data_directory_test.cc
    storage/journal_file_test.cc
  )
  target_link_libraries(rsp_storage_tests PRIVATE rsp_storage GTest::gtest_main)
  rsp_set_warnings(rsp_storage_tests)
  gtest_discover_tests(rsp_storage_tests DISCOVERY_TIMEOUT 60)

  # Who may call the server: principals, roles, per-call checks, audit, TLS.
  add_library(rsp_security
    security/access_control.cc
    security/principals.cc
    security/server_tls.cc
  )
  target_link_libraries(rsp_security PUBLIC rsp_proto_conversion spdlog::spdlog OpenSSL::Crypto)
  rsp_set_warnings(rsp_security)

  add_library(rsp_api
    api/ingest_reactor.cc
    api/rate_buckets.cc
    api/map_calls.cc
    api/service_context.cc
    api/session_conversion.cc
    api/session_creation.cc
    api/session_handlers.cc
    api/slam_service.cc
    api/watch_reactor.cc
    metrics/prometheus_text.cc
    rsp_server.cc
  )
  target_link_libraries(rsp_api PUBLIC rsp_proto_conversion rsp_session rsp_storage rsp_security
    rsp_http
    spdlog::spdlog
    gRPC::grpc++_reflection absl::synchronization)
  rsp_set_warnings(rsp_api)

  add_executable(rsp-server server_main.cc)
  target_link_libraries(rsp-server PRIVATE rsp_api)
  rsp_set_warnings(rsp-server)
endif()
