// The numeric tables every dataset reader starts from (Victoria Park CSV, MRCLAM .dat).
#include <cstddef>
#include <cstdint>
#include <sstream>
#include <string>

#include "clients/datasets/dataset.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  std::istringstream in(std::string(reinterpret_cast<const char*>(data) + 1, size - 1));
  std::vector<std::vector<double>> rows;
  rsp::clients::ReadNumericTable(in, "fuzz", data[0] % 8, &rows);
  return 0;
}
