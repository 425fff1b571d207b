#include <iostream>

#include "clients/eval/eval_command.h"

int main(int argc, char** argv) {
  return rsp::clients::RunEvalCommand({argv + 1, argv + argc}, std::cout, std::cerr);
}
