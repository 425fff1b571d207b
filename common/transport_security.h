#ifndef RSP_COMMON_TRANSPORT_SECURITY_H_
#define RSP_COMMON_TRANSPORT_SECURITY_H_

#include <algorithm>
#include <string>
#include <string_view>

#include "common/text_file.h"
#include "core/common/status.h"

// What the server and the clients share about transport security.
namespace rsp::common {

// Whether HOST:PORT names this machine's loopback (127.0.0.0/8, ::1, localhost): the only
// place plaintext is allowed without --insecure.
inline bool IsLoopback(const std::string& host_port) {
  std::string host = host_port.substr(0, host_port.rfind(':'));
  if (host.size() >= 2 && host.front() == '[' && host.back() == ']') {
    host = host.substr(1, host.size() - 2);
  }
  if (host.compare(0, 5, "ipv4:") == 0) host = host.substr(5);
  return host == "localhost" || host == "::1" || host.compare(0, 4, "127.") == 0;
}

// Visible ASCII only (0x21-0x7e): what a bearer token or the session routing header may carry.
// gRPC aborts the process on a header value with a control character or a non-ASCII byte.
inline bool IsHeaderToken(std::string_view text) {
  return std::all_of(text.begin(), text.end(), [](char c) { return c > 0x20 && c < 0x7f; });
}

// A PEM file's text; `flag` names it in the error.
inline core::Status ReadPemFile(const std::string& path, const std::string& flag,
                                std::string* text) {
  if (!ReadTextFile(path, flag, text).ok() || text->find("-----BEGIN ") == std::string::npos) {
    return core::Status::InvalidArgument(flag + " " + path + ": not a readable PEM file");
  }
  return core::Status::Ok();
}

}  // namespace rsp::common

#endif  // RSP_COMMON_TRANSPORT_SECURITY_H_
