// Commands that run in-process, without a server.
#pragma once

#include <iosfwd>
#include <cstdint>
#include <string>
#include <vector>

#include "plot.hpp"

namespace impactsim::client {

struct SimulateOptions {
  std::string file;
  std::vector<std::string> overrides;  // --set PATH=VALUE, in order
  bool json = false;
  std::string csv_path;  // empty: no CSV
  bool include_samples = true;
  std::vector<std::string> expectations;  // --expect 'impulse < 70'
  std::string junit_path;                 // --junit OUT.xml
  bool strict = false;                    // --strict: any run-health warning is exit 1
  std::string reference_path;             // --reference RESULT.json: what ref.* reads
};
// impactctl simulate FILE: exit code per exit_codes.hpp.
int run_simulate(const SimulateOptions& options, std::ostream& out, std::ostream& err);

struct EvalOptions {
  std::string file;
  std::vector<std::string> overrides;
  std::string states_path;  // JSON Lines, "-" for standard input
  bool json = false;        // JSON Lines out (the default is a short table)
};
// impactctl eval FILE --states STATES.jsonl
int run_eval(const EvalOptions& options, std::ostream& out, std::ostream& err);

struct BatchOptions {
  std::string file;
  std::vector<std::string> overrides;
  std::vector<std::string> variants;  // compare: preset[+PATH=VALUE...]
  std::vector<std::string> axes;      // sweep: PATH=v1,v2 | PATH=start:stop:count
  bool json = false;
  std::string csv_path;
  int threads = 0;  // 0: every core
  std::vector<std::string> expectations;  // compare: checked on every variant
  std::string junit_path;
  std::string plot_dir;  // --plot DIR: impulse and peak torque against the first label
  PlotStyle plot_style;
  bool strict = false;   // --strict: any run-health warning is exit 1
  // sweep --random N: Monte Carlo trials instead of a grid (axes empty).
  long long random = 0;
  std::uint64_t seed = 1;
  std::vector<std::string> perturb;  // PATH=±A or PATH=±A%
};
// impactctl compare FILE --variants a,b,c (in-process)
int run_compare(const BatchOptions& options, std::ostream& out, std::ostream& err);
// sweep takes --axis or --random (with --perturb), not both; false with the
// message on `err` otherwise.
bool sweep_mode_ok(const BatchOptions& options, std::ostream& err);
// impactctl sweep FILE --axis ... | --random N --perturb ... (in-process)
int run_sweep(const BatchOptions& options, std::ostream& out, std::ostream& err);

struct BatchRow;
// Writes the CSV, prints the table or JSON and returns the exit code of a batch.
int finish_batch(const BatchOptions& options, const std::vector<std::string>& label_names,
                 const std::vector<BatchRow>& rows, std::ostream& out, std::ostream& err);

// impactctl scenario --print-default: the paper's proposed scenario with
// every field written out.
int run_print_default(bool json, std::ostream& out);

}  // namespace impactsim::client
