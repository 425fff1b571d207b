#ifndef RSP_CLIENTS_WEB_WEB_ASSETS_H_
#define RSP_CLIENTS_WEB_WEB_ASSETS_H_

#include <string_view>

// The viewer's page, script and style sheet (clients/web/assets), built into rsp-web so that
// it serves them itself: nothing is fetched from anywhere else.
namespace rsp::clients {

struct WebAsset {
  std::string_view path;  // "/index.html"
  std::string_view content_type;
  std::string_view content;
};

// Null when no asset has that path.
const WebAsset* FindWebAsset(std::string_view path);

}  // namespace rsp::clients

#endif  // RSP_CLIENTS_WEB_WEB_ASSETS_H_
