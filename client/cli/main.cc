// reacqctl: see `reacqctl --help`.
#include <iostream>
#include <string>
#include <vector>

#include "client/cli/reacqctl.h"

int main(int argc, char** argv) {
  return reacq::cli::Run(std::vector<std::string>(argv + 1, argv + argc), std::cout, std::cerr);
}
