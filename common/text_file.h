#ifndef RSP_COMMON_TEXT_FILE_H_
#define RSP_COMMON_TEXT_FILE_H_

#include <string>

#include "core/common/status.h"

namespace rsp::common {

// A whole text file; NOT_FOUND "cannot read WHAT PATH" when it cannot be opened.
core::Status ReadTextFile(const std::string& path, const std::string& what, std::string* text);

}  // namespace rsp::common

#endif  // RSP_COMMON_TEXT_FILE_H_
