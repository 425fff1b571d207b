// Player writelog files as both log readers take them (the bridge's --log, rsp-player-sim --log).
#include <cstddef>
#include <cstdint>
#include <sstream>
#include <string>

#include "clients/player/player_log.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  std::istringstream in(std::string(reinterpret_cast<const char*>(data), size));
  rsp::clients::PlayerLogReader reader(&in);
  while (reader.Next()) {
  }
  return 0;
}
