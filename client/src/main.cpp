// impactctl: the thin command-line client of impactsim.
#include <CLI/CLI.hpp>

#include <iostream>

#include "exit_codes.hpp"
#include "local_commands.hpp"

using namespace impactsim::client;

int main(int argc, char** argv) {
  CLI::App app{"impactctl: impact-aware control of redundant arms (Chung et al.), "
               "simulated in-process or on an impactsim server.\n"
               "Exit codes: 0 ok, 1 simulation failed, 2 invalid input, 3 server unreachable, "
               "4 expectation failed."};
  app.require_subcommand(1);

  SimulateOptions sim;
  CLI::App* simulate = app.add_subcommand("simulate", "Run a scenario file in-process and print its summary");
  simulate->add_option("FILE", sim.file, "Scenario file (YAML or JSON, '-' for stdin)")->required();
  simulate->add_flag("--json", sim.json, "Print the whole Result as JSON (proto field names), samples included");
  simulate->add_option("--csv", sim.csv_path, "Also write the samples as CSV to this file");
  bool no_samples = false;
  simulate->add_flag("--no-samples", no_samples, "With --json: leave the samples out");
  simulate->add_option("--set", sim.overrides,
                       "Override a scenario field: PATH=VALUE, e.g. simulation.dt=0.0005, "
                       "initial.theta_deg[2]=0.01, controller.preset=baseline (repeatable)");

  EvalOptions ev;
  CLI::App* eval = app.add_subcommand(
      "eval", "Evaluate the scenario's controller at given states, without simulating");
  eval->add_option("FILE", ev.file, "Scenario file (arm, walls and controller are used)")->required();
  eval->add_option("--states", ev.states_path,
                   "JSON Lines, one state per line: {\"theta\": [...], \"theta_dot\": [...], "
                   "\"x_desired\": [...], \"xdot_desired\": [...], \"xddot_desired\": [...]} "
                   "('-' for stdin)")
      ->required();
  eval->add_option("--set", ev.overrides, "Override a scenario field: PATH=VALUE (repeatable)");
  eval->add_flag("--json", ev.json, "One JSON object per input line (M, N, J, H, grad H, kappa_max, terms, tau, ...)");

  BatchOptions cmp;
  cmp.variants = {"min_norm", "baseline", "proposed"};
  CLI::App* compare = app.add_subcommand(
      "compare", "Run one scenario under several controller variants and print the paper-style table");
  compare->add_option("FILE", cmp.file, "Scenario file")->required();
  compare->add_option("--variants", cmp.variants,
                      "Comma-separated variants: a preset (min_norm, baseline, proposed), "
                      "optionally with overrides joined by '+', e.g. "
                      "proposed+controller.kappa_mode=bounded")
      ->delimiter(',')
      ->capture_default_str();
  compare->add_option("--set", cmp.overrides, "Override a scenario field for every variant: PATH=VALUE (repeatable)");
  compare->add_flag("--local", "Run in-process (the only mode until a server is configured)");
  compare->add_flag("--json", cmp.json, "Print the rows as a JSON array of summaries");
  compare->add_option("--csv", cmp.csv_path, "Also write the table as CSV");
  compare->add_option("--threads", cmp.threads, "Worker threads (0: every core)")->capture_default_str();

  BatchOptions swp;
  CLI::App* sweep = app.add_subcommand(
      "sweep", "Run a scenario over a grid of field values (the cartesian product of the axes)");
  sweep->add_option("FILE", swp.file, "Scenario file")->required();
  sweep->add_option("--axis", swp.axes,
                    "PATH=v1,v2,... or PATH=start:stop:count (count values, both ends included), "
                    "e.g. controller.kappa=0:20000:11 or simulation.dt=0.0005,0.001,0.002 (repeatable)")
      ->required();
  sweep->add_option("--set", swp.overrides, "Override a scenario field for every point: PATH=VALUE (repeatable)");
  sweep->add_flag("--local", "Run in-process (the only mode until a server is configured)");
  sweep->add_flag("--json", swp.json, "Print the rows as a JSON array of summaries");
  sweep->add_option("--csv", swp.csv_path, "Also write the table as CSV");
  sweep->add_option("--threads", swp.threads, "Worker threads (0: every core)")->capture_default_str();

  bool print_default = false, default_json = false;
  CLI::App* scenario = app.add_subcommand("scenario", "Scenario helpers");
  scenario->add_flag("--print-default", print_default,
                     "Print a complete default scenario (the paper's proposed run)")
      ->required();
  scenario->add_flag("--json", default_json, "Print it as plain JSON instead of commented YAML");

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);
    return code == 0 ? kExitOk : kExitInvalidInput;
  }
  if (*simulate) {
    sim.include_samples = !no_samples;
    return run_simulate(sim, std::cout, std::cerr);
  }
  if (*eval) return run_eval(ev, std::cout, std::cerr);
  if (*compare) return run_compare(cmp, std::cout, std::cerr);
  if (*sweep) return run_sweep(swp, std::cout, std::cerr);
  if (*scenario) return run_print_default(default_json, std::cout);
  return kExitInvalidInput;
}
