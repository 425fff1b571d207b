#ifndef RSP_COMMON_COMMAND_LINE_H_
#define RSP_COMMON_COMMAND_LINE_H_

#include <pthread.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <string>
#include <vector>

// The command lines of the server and the clients (CLI11): unknown flags, malformed numbers and
// missing values are errors that name the flag.
namespace rsp::common {

// Parses `args` (the arguments after the program's name) into `app`. Returns -1 to go on,
// else the exit code: 0 after --help (printed to `out`), 2 after an error (printed to `err`
// with the program's name and a pointer to --help).
inline int ParseCommandLine(CLI::App* app, std::vector<std::string> args, std::ostream& out,
                            std::ostream& err) {
  std::reverse(args.begin(), args.end());  // CLI11 takes them last first.
  try {
    app->parse(std::move(args));
  } catch (const CLI::CallForHelp&) {
    out << app->help();
    return 0;
  } catch (const CLI::ParseError& error) {
    err << app->get_name() << ": " << error.what() << "\nRun with --help for more.\n";
    return 2;
  }
  return -1;
}

inline int ParseCommandLine(CLI::App* app, int argc, char** argv) {
  return ParseCommandLine(app, std::vector<std::string>(argv + 1, argv + argc), std::cout,
                          std::cerr);
}

// A server's main: SIGINT and SIGTERM blocked here, before any thread starts (each inherits the
// mask), so that WaitForStopSignal takes them synchronously instead of a handler.
inline sigset_t BlockStopSignals() {
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);
  return signals;
}

// Waits for one of BlockStopSignals' signals; returns its number.
inline int WaitForStopSignal(const sigset_t& signals) {
  int signal = 0;
  sigwait(&signals, &signal);
  return signal;
}

// --port-file: the port, written whole (to a temporary, then renamed) so that a reader polling
// the file never sees half a number. False when it cannot be written.
inline bool WritePortFile(const std::string& path, int port) {
  const std::string temporary = path + ".tmp";
  std::ofstream file(temporary);
  file << port << "\n";
  file.close();
  return file && std::rename(temporary.c_str(), path.c_str()) == 0;
}

// HOST:PORT with a port in 0..65535 (0: the server picks one).
inline const CLI::Validator kHostPort(
    [](std::string& value) -> std::string {
      const size_t colon = value.rfind(':');
      if (colon == std::string::npos || colon == 0 || colon + 1 == value.size()) {
        return "expected HOST:PORT, got '" + value + "'";
      }
      const std::string port = value.substr(colon + 1);
      if (port.find_first_not_of("0123456789") != std::string::npos || port.size() > 5 ||
          std::stoi(port) > 65535) {
        return "the port of '" + value + "' is not a number in 0..65535";
      }
      return {};
    },
    "HOST:PORT");

// A number (the whole text) at least `minimum`, or above it with `strictly`.
inline CLI::Validator NumberAtLeast(double minimum, bool strictly) {
  return CLI::Validator(
      [minimum, strictly](std::string& value) -> std::string {
        char* end = nullptr;
        const double number = std::strtod(value.c_str(), &end);
        if (value.empty() || end != value.c_str() + value.size() || !std::isfinite(number)) {
          return "expected a number, got '" + value + "'";
        }
        if (strictly ? !(number > minimum) : !(number >= minimum)) {
          char bound[32];
          std::snprintf(bound, sizeof(bound), "%g", minimum);
          return std::string("must be ") + (strictly ? "> " : ">= ") + bound + ", got " + value;
        }
        return {};
      },
      strictly ? "POSITIVE" : "NON-NEGATIVE");
}
inline const CLI::Validator kPositive = NumberAtLeast(0.0, true);
inline const CLI::Validator kNonNegative = NumberAtLeast(0.0, false);

}  // namespace rsp::common

#endif  // RSP_COMMON_COMMAND_LINE_H_
