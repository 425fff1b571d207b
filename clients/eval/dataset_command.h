#ifndef RSP_CLIENTS_EVAL_DATASET_COMMAND_H_
#define RSP_CLIENTS_EVAL_DATASET_COMMAND_H_

#include <ostream>
#include <string>
#include <vector>

namespace rsp::clients {

// rsp-eval --dataset ...: runs a recorded dataset through a server and scores it; returns the
// process exit code (0 ran and reported, 1 the run failed, 2 bad command line).
int RunDatasetEvalCommand(const std::vector<std::string>& args, std::ostream& out,
                          std::ostream& err);

// The text of configs/NAME.textproto as built in (victoria_park, mrclam, pioneer_hokuyo), or
// empty.
std::string EmbeddedConfig(const std::string& name);

}  // namespace rsp::clients

#endif  // RSP_CLIENTS_EVAL_DATASET_COMMAND_H_
