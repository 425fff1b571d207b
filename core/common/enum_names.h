#ifndef RSP_CORE_COMMON_ENUM_NAMES_H_
#define RSP_CORE_COMMON_ENUM_NAMES_H_

#include <cstddef>
#include <optional>
#include <string_view>

// An enum's names as one table, read both ways: a value's name for logs and reports, and the
// value a name on a command line means. One list instead of a switch and a parser that spell
// every name twice.
namespace rsp::core {

template <typename Enum>
struct EnumName {
  Enum value;
  const char* name;
};

// `unknown` for a value the table does not list (a corrupt or newer value).
template <typename Enum, size_t N>
constexpr const char* NameOf(const EnumName<Enum> (&names)[N], Enum value,
                             const char* unknown = "unknown") {
  for (const auto& entry : names) {
    if (entry.value == value) return entry.name;
  }
  return unknown;
}

template <typename Enum, size_t N>
std::optional<Enum> ParseName(const EnumName<Enum> (&names)[N], std::string_view name) {
  for (const auto& entry : names) {
    if (name == entry.name) return entry.value;
  }
  return std::nullopt;
}

}  // namespace rsp::core

#endif  // RSP_CORE_COMMON_ENUM_NAMES_H_
