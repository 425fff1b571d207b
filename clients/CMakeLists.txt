# rsp_client: the client side of rsp.v1 (sessions, resuming sensor streams, watching).
add_library(rsp_client lib/rsp_client.cc)
target_link_libraries(rsp_client PUBLIC rsp_api)
rsp_set_warnings(rsp_client)

add_executable(rsp-watch watch/rsp_watch_main.cc)
target_link_libraries(rsp-watch PRIVATE rsp_client)
rsp_set_warnings(rsp-watch)

add_subdirectory(eval)
add_subdirectory(player)
