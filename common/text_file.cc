#include "common/text_file.h"

#include <fstream>
#include <sstream>

namespace rsp::common {

core::Status ReadTextFile(const std::string& path, const std::string& what, std::string* text) {
  std::ifstream file(path);
  if (!file) return core::Status::NotFound("cannot read " + what + " " + path);
  std::stringstream content;
  content << file.rdbuf();
  *text = content.str();
  return core::Status::Ok();
}

}  // namespace rsp::common
