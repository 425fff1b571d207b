#include "proto/config_aliases.h"

#include <cctype>
#include <nlohmann/json.hpp>
#include <utility>

namespace rsp::proto {
namespace {

// Fields renamed since rsp.v1 began (same number, new name): old -> new.
const std::vector<std::pair<std::string, std::string>>& RenamedFields() {
  static const auto* const renamed = new std::vector<std::pair<std::string, std::string>>{
      {"robot_T_sensor", "robot_t_sensor"},  // LaserConfig, renamed 2026-12-15.
  };
  return *renamed;
}

// SessionConfig.extractor (field 3, one cylinder extractor) became `repeated extractors`.
constexpr char kOldExtractor[] = "extractor";

std::string RenameNote(const std::string& old_name, const std::string& new_name) {
  return "config field '" + old_name + "' is deprecated: write '" + new_name + "'";
}

std::string ExtractorNote() {
  return "config field 'extractor { ... }' is deprecated: write 'extractors { cylinders { ... } }'";
}

bool IsIdentifierStart(char c) { return std::isalpha(static_cast<unsigned char>(c)) || c == '_'; }
bool IsIdentifierChar(char c) { return std::isalnum(static_cast<unsigned char>(c)) || c == '_'; }

// A text-format scanner that knows just enough to find field names: it skips comments and
// quoted strings, and tracks the nesting of { } and < >.
class TextScanner {
 public:
  explicit TextScanner(const std::string& text) : text_(text) {}

  // The next significant character's offset at or after `from` (text_.size() at the end).
  size_t SkipSpace(size_t from) const {
    while (from < text_.size()) {
      if (text_[from] == '#') {
        while (from < text_.size() && text_[from] != '\n') ++from;
      } else if (std::isspace(static_cast<unsigned char>(text_[from]))) {
        ++from;
      } else {
        break;
      }
    }
    return from;
  }

  // Past a quoted string starting at `from`.
  size_t SkipString(size_t from) const {
    const char quote = text_[from++];
    while (from < text_.size() && text_[from] != quote) from += text_[from] == '\\' ? 2 : 1;
    return std::min(from + 1, text_.size());
  }

  // The offset of the brace closing the one at `open`, or npos.
  size_t MatchingClose(size_t open) const {
    int depth = 0;
    for (size_t k = open; k < text_.size();) {
      k = SkipSpace(k);
      if (k >= text_.size()) break;
      const char c = text_[k];
      if (c == '"' || c == '\'') {
        k = SkipString(k);
        continue;
      }
      if (c == '{' || c == '<') ++depth;
      if ((c == '}' || c == '>') && --depth == 0) return k;
      ++k;
    }
    return std::string::npos;
  }

 private:
  const std::string& text_;
};

}  // namespace

std::string UpgradeConfigText(const std::string& text, std::vector<std::string>* notes) {
  TextScanner scanner(text);
  std::string out;
  int depth = 0;
  char previous = 0;  // The last significant character copied: ':' means a value follows.
  for (size_t k = 0; k < text.size();) {
    const size_t start = k;
    k = scanner.SkipSpace(k);
    out.append(text, start, k - start);
    if (k >= text.size()) break;
    const char c = text[k];
    if (c == '"' || c == '\'') {
      const size_t end = scanner.SkipString(k);
      out.append(text, k, end - k);
      k = end;
      previous = c;
      continue;
    }
    if (!IsIdentifierStart(c)) {
      if (c == '{' || c == '<') ++depth;
      if (c == '}' || c == '>') --depth;
      out += c;
      previous = c;
      ++k;
      continue;
    }
    size_t end = k;
    while (end < text.size() && IsIdentifierChar(text[end])) ++end;
    std::string word = text.substr(k, end - k);
    const bool field_name = previous != ':';
    previous = 'a';
    if (field_name && depth == 0 && word == kOldExtractor) {
      size_t open = scanner.SkipSpace(end);
      if (open < text.size() && text[open] == ':') open = scanner.SkipSpace(open + 1);
      const size_t close = open < text.size() && (text[open] == '{' || text[open] == '<')
                               ? scanner.MatchingClose(open)
                               : std::string::npos;
      if (close != std::string::npos) {  // Else the parser reports the malformed field.
        out += "extractors { cylinders { ";
        out += UpgradeConfigText(text.substr(open + 1, close - open - 1), notes);
        out += " } }";
        notes->push_back(ExtractorNote());
        k = close + 1;
        previous = '}';
        continue;
      }
    }
    if (field_name) {
      for (const auto& [old_name, new_name] : RenamedFields()) {
        if (word == old_name) {
          notes->push_back(RenameNote(old_name, new_name));
          word = new_name;
        }
      }
    }
    out += word;
    k = end;
  }
  return out;
}

namespace {

// protobuf's JSON names: lowerCamelCase of the proto name.
std::string CamelCase(const std::string& name) {
  std::string out;
  bool upper = false;
  for (const char c : name) {
    if (c == '_') {
      upper = true;
      continue;
    }
    out += upper ? static_cast<char>(std::toupper(static_cast<unsigned char>(c))) : c;
    upper = false;
  }
  return out;
}

void UpgradeJsonObject(nlohmann::json* object, bool top, std::vector<std::string>* notes) {
  if (!object->is_object()) return;
  for (const auto& [old_name, new_name] : RenamedFields()) {
    // robot_T_sensor's camelCase is today's robotTSensor, so only the proto spelling moves.
    if (object->contains(old_name) && CamelCase(old_name) != old_name) {
      (*object)[new_name] = std::move((*object)[old_name]);
      object->erase(old_name);
      notes->push_back(RenameNote(old_name, new_name));
    }
  }
  if (top && object->contains(kOldExtractor) && !object->contains("extractors")) {
    nlohmann::json cylinders = std::move((*object)[kOldExtractor]);
    object->erase(kOldExtractor);
    (*object)["extractors"] = nlohmann::json::array({{{"cylinders", std::move(cylinders)}}});
    notes->push_back(ExtractorNote());
  }
  for (auto& [key, value] : object->items()) {
    if (value.is_object()) UpgradeJsonObject(&value, false, notes);
    if (value.is_array()) {
      for (auto& element : value) UpgradeJsonObject(&element, false, notes);
    }
  }
}

}  // namespace

std::string UpgradeConfigJson(const std::string& json, std::vector<std::string>* notes) {
  nlohmann::json parsed = nlohmann::json::parse(json, nullptr, /*allow_exceptions=*/false);
  if (!parsed.is_object()) return json;
  const size_t before = notes->size();
  UpgradeJsonObject(&parsed, true, notes);
  return notes->size() == before ? json : parsed.dump();
}

}  // namespace rsp::proto
