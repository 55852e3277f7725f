// Commands that run in-process, without a server.
#pragma once

#include <iosfwd>
#include <string>

namespace impactsim::client {

struct SimulateOptions {
  std::string file;
  bool json = false;
  std::string csv_path;  // empty: no CSV
  bool include_samples = true;
};
// impactctl simulate FILE: exit code per exit_codes.hpp.
int run_simulate(const SimulateOptions& options, std::ostream& out, std::ostream& err);

struct EvalOptions {
  std::string file;
  std::string states_path;  // JSON Lines, "-" for standard input
  bool json = false;        // JSON Lines out (the default is a short table)
};
// impactctl eval FILE --states STATES.jsonl
int run_eval(const EvalOptions& options, std::ostream& out, std::ostream& err);

// impactctl scenario --print-default: the paper's proposed scenario with
// every field written out.
int run_print_default(bool json, std::ostream& out);

}  // namespace impactsim::client
