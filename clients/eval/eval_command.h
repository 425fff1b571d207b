#ifndef RSP_CLIENTS_EVAL_EVAL_COMMAND_H_
#define RSP_CLIENTS_EVAL_EVAL_COMMAND_H_

#include <ostream>
#include <string>
#include <vector>

namespace rsp::clients {

// rsp-eval's whole command line behaviour; returns the process exit code.
// 0: ran and reported; 1: the run failed; 2: bad command line.
int RunEvalCommand(const std::vector<std::string>& args, std::ostream& out, std::ostream& err);

}  // namespace rsp::clients

#endif  // RSP_CLIENTS_EVAL_EVAL_COMMAND_H_
