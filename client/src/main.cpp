// impactctl: the thin command-line client of impactsim.
#include <CLI/CLI.hpp>

#include <cmath>
#include <iostream>
#include <string>

#include "exit_codes.hpp"
#include "ci.hpp"
#include "impactsim/schema/convert.hpp"
#include "impactsim/schema/document.hpp"
#include "impactsim/schema/numbers.hpp"
#include "local_commands.hpp"
#include "plot.hpp"
#include "remote.hpp"
#include "watch.hpp"

using namespace impactsim;
using namespace impactsim::client;

namespace {

// A time in seconds for a deadline or a timeout: a finite number in
// [0, kMaxSeconds] (0: none, where the option says so). Past ~31 years a
// deadline would overflow the clocks' nanoseconds.
const CLI::Validator kSeconds(
    [](std::string& text) -> std::string {
      double v = 0.0;
      try {
        std::size_t used = 0;
        v = std::stod(text, &used);
        if (used != text.size()) v = NAN;
      } catch (const std::exception&) {
        v = NAN;
      }
      if (!(v >= 0.0 && v <= kMaxSeconds))
        return "must be a number of seconds in 0.." + std::to_string(static_cast<long long>(kMaxSeconds)) +
               ", got '" + text + "'";
      return "";
    },
    "SECONDS");

// A seed: a decimal integer in 0..2^64-1 (CLI11 would saturate larger ones
// and wrap negative ones).
const CLI::Validator kSeed(
    [](std::string& text) -> std::string {
      std::uint64_t v = 0;
      if (schema::parse_unsigned(text, v)) return "";
      return "must be an integer in 0..18446744073709551615, got '" + text + "'";
    },
    "UINT64");

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"impactctl: impact-aware control of redundant arms (Chung et al.), "
               "simulated in-process or on an impactsim server.\n"
               "Exit codes: 0 ok, 1 simulation/job failed (or --strict and a run-health warning), "
               "2 invalid input, 3 server unreachable or timed out, 4 expectation failed "
               "(docs/cli.md has the table per command)."};
  app.require_subcommand(1);
  app.set_version_flag("--version", std::string("impactctl ") + IMPACTSIM_VERSION,
                       "Print the project version and exit");

  Connection conn;
  app.add_option("--server", conn.server, "impactsim-server address (host:port, or a gRPC target)")
      ->envname("IMPACTSIM_SERVER")->capture_default_str();
  app.add_option("--token", conn.token, "Bearer token for a server started with --token")
      ->envname("IMPACTSIM_TOKEN");
  app.add_option("--tls-ca", conn.tls_ca, "PEM CA that signed the server's certificate (enables TLS)")
      ->envname("IMPACTCTL_TLS_CA");
  app.add_option("--tls-cert", conn.tls_cert, "PEM client certificate (mTLS)")->envname("IMPACTCTL_TLS_CERT");
  app.add_option("--tls-key", conn.tls_key, "PEM key of --tls-cert")->envname("IMPACTCTL_TLS_KEY");
  app.add_option("--rpc-timeout", conn.timeout, "Deadline of each unary call, s (0: none)")
      ->capture_default_str()->check(kSeconds);
  app.add_option("--retries", conn.retries, "Retries on UNAVAILABLE, with backoff")
      ->capture_default_str()->check(CLI::Range(0, 100));

  // ---- in-process
  SimulateOptions sim;
  bool no_samples = false;
  CLI::App* simulate = app.add_subcommand("simulate", "Run a scenario file in-process and print its summary");
  simulate->add_option("FILE", sim.file, "Scenario file (YAML or JSON, '-' for stdin)")->required();
  simulate->add_flag("--json", sim.json, "Print the whole Result as JSON (proto field names), samples included");
  simulate->add_option("--csv", sim.csv_path, "Also write the samples as CSV to this file");
  simulate->add_flag("--no-samples", no_samples, "With --json: leave the samples out");
  const std::string expect_help =
      std::string("Fail with exit 4 unless this holds (a FAILED run exits 1 and is not checked), e.g. 'impulse < 70', 'peak_torque[0] <= 400', "
                  "'end_reason == impact' (repeatable). Metrics: ") + expectation_metrics();
  simulate->add_option("--expect", sim.expectations, expect_help);
  simulate->add_option("--junit", sim.junit_path, "Write the expectations as a JUnit XML report");
  const std::string strict_help =
      "Exit 1 if the run carries a run-health warning (tracking error, torque limit, ...), naming it";
  const std::string reference_help =
      "A RESULT.json (simulate/run/result --json) of the same scenario (another controller at most) "
      "that expectations read as ref.METRIC, e.g. 'impulse <= 1.02 * ref.impulse'";
  simulate->add_flag("--strict", sim.strict, strict_help);
  simulate->add_option("--reference", sim.reference_path, reference_help);
  simulate->add_option("--set", sim.overrides,
                       "Override a scenario field: PATH=VALUE, e.g. simulation.dt=0.0005, "
                       "initial.theta_deg[2]=0.01, controller.preset=baseline (repeatable)");

  EvalOptions ev;
  CLI::App* eval = app.add_subcommand(
      "eval", "Evaluate the scenario's controller at given states, without simulating");
  eval->add_option("FILE", ev.file, "Scenario file (arm, walls and controller are used)")->required();
  eval->add_option("--states", ev.states_path,
                   "JSON Lines, one state per line: {\"theta\": [...] or \"theta_deg\", "
                   "\"theta_dot\", \"x_desired\", \"xdot_desired\", \"xddot_desired\"} ('-' for stdin)")
      ->required();
  eval->add_option("--set", ev.overrides, "Override a scenario field: PATH=VALUE (repeatable)");
  eval->add_flag("--json", ev.json, "One JSON object per input line (M, N, J, H, grad H, kappa_max, terms, tau, ...)");

  auto plot_style_options = [](CLI::App* cmd, PlotStyle& style) {
    cmd->add_option("--format", style.formats, "Figure formats, comma-separated: svg, png")
        ->delimiter(',')->capture_default_str();
    cmd->add_flag("--log-x", style.log_x, "Sweep figures: log scale on the swept axis (its values must be > 0)");
    cmd->add_option("--gnuplot", style.gnuplot, "The gnuplot program that draws the figures")
        ->envname("IMPACTCTL_GNUPLOT")->capture_default_str();
  };

  // ---- batches: on the server, or --local
  auto batch_options = [&](CLI::App* cmd, BatchOptions& o, bool& local) {
    cmd->add_option("--set", o.overrides, "Override a scenario field for every run: PATH=VALUE (repeatable)");
    cmd->add_flag("--local", local, "Run in-process on every core instead of on the server");
    cmd->add_flag("--json", o.json, "Print the rows as a JSON array of summaries");
    cmd->add_option("--csv", o.csv_path, "Also write the table as CSV");
    cmd->add_option("--threads", o.threads, "With --local: worker threads (0: every core)")
        ->capture_default_str()->check(CLI::Range(0, 4096));
    cmd->add_option("--expect", o.expectations, expect_help + " — checked on every row");
    cmd->add_option("--junit", o.junit_path, "Write the expectations as a JUnit XML report (a test case per row)");
    cmd->add_flag("--strict", o.strict, strict_help + " (on any row)");
    cmd->add_option("--plot", o.plot_dir, "Also draw impulse and peak torque against the first label into this directory");
    plot_style_options(cmd, o.plot_style);
  };
  BatchOptions cmp;
  bool cmp_local = false;
  cmp.variants = {"min_norm", "baseline", "proposed"};
  CLI::App* compare = app.add_subcommand(
      "compare", "Run one scenario under several controller variants and print the paper-style table");
  compare->add_option("FILE", cmp.file, "Scenario file")->required();
  compare->add_option("--variants", cmp.variants,
                      "Comma-separated variants: a preset (min_norm, baseline, proposed, robust, qp), "
                      "optionally with overrides joined by '+', e.g. proposed+controller.kappa_mode=bounded")
      ->delimiter(',')->capture_default_str()
      ->check(CLI::Validator(
          [](std::string& v) -> std::string {
            // The preset itself is checked as --set controller.preset=NAME is.
            if (v.empty() || v.front() == '+')
              return "a variant starts with its preset (min_norm, baseline, proposed, robust, qp), got '" + v + "'";
            return "";
          },
          "VARIANT"));
  batch_options(compare, cmp, cmp_local);

  BatchOptions swp;
  bool swp_local = false;
  CLI::App* sweep = app.add_subcommand(
      "sweep", "Run a scenario over a grid of field values (the cartesian product of the axes)");
  sweep->add_option("FILE", swp.file, "Scenario file")->required();
  sweep->add_option("--axis", swp.axes,
                    "PATH=v1,v2,... or PATH=start:stop:count (count values, both ends included), "
                    "e.g. controller.kappa=0:20000:11 or simulation.dt=0.0005,0.001,0.002 (repeatable)");
  sweep->add_option("--random", swp.random,
                    "Monte Carlo instead of a grid: N seeded random trials of the --perturb perturbations; "
                    "prints p5/p50/p95/max of impulse, peak torque and the jump metrics");
  sweep->add_option("--seed", swp.seed, "With --random: the seed (the same seed, the same trials)")
      ->capture_default_str()->check(kSeed);
  sweep->add_option("--perturb", swp.perturb,
                    "With --random: PATH=±A (uniform in [-A, A)) or PATH=±A% (relative), e.g. "
                    "walls[0].restitution=±0.05 or 'arm.links[*].mass=±2%' (repeatable)");
  batch_options(sweep, swp, swp_local);

  // ---- server jobs
  RemoteOptions ro;
  auto scenario_options = [&](CLI::App* cmd) {
    cmd->add_option("FILE", ro.file, "Scenario file (YAML or JSON, '-' for stdin)")->required();
    cmd->add_option("--set", ro.overrides, "Override a scenario field: PATH=VALUE (repeatable)");
    cmd->add_option("--idempotency-key", ro.idempotency_key,
                    "Retrying with the same key returns the same job (default: a fresh key per call)");
  };
  auto job_argument = [&](CLI::App* cmd) { cmd->add_option("JOB", ro.job_id, "Job id")->required(); };
  CLI::App* submit = app.add_subcommand("submit", "Submit a scenario to the server and print the job id");
  scenario_options(submit);
  submit->add_flag("--json", ro.json, "Print the Job as JSON");
  CLI::App* status = app.add_subcommand("status", "Show a job's state");
  job_argument(status);
  status->add_flag("--json", ro.json, "Print the Job as JSON (summary included once finished)");
  CLI::App* wait = app.add_subcommand("wait", "Wait for a job to finish (progress bar on a terminal)");
  job_argument(wait);
  wait->add_option("--timeout", ro.wait_timeout, "Give up after this many seconds (exit 3); 0: never")
      ->capture_default_str()->check(kSeconds);
  wait->add_flag("--json", ro.json, "Print the final Job as JSON");
  wait->add_flag("--quiet", ro.quiet, "No progress bar");
  CLI::App* result = app.add_subcommand("result", "Fetch a finished job's result");
  job_argument(result);
  result->add_flag("--json", ro.json, "Print the Result as JSON");
  result->add_option("--csv", ro.csv_path, "Write the samples as CSV");
  bool result_no_samples = false;
  result->add_flag("--no-samples", result_no_samples, "Summary and impacts only");
  result->add_flag("--strict", ro.strict, strict_help);
  result->add_option("--sample-every", ro.sample_every, "Every k-th sample (the last always)")
      ->capture_default_str();
  CLI::App* cancel = app.add_subcommand("cancel", "Cancel a queued or running job");
  job_argument(cancel);
  cancel->add_flag("--json", ro.json, "Print the Job as JSON (as the server reports it after the request)");
  cancel->add_flag("--no-wait", ro.no_wait, "Do not wait (at most 5 s) for a running job to reach its end state");
  CLI::App* list = app.add_subcommand(
      "list", "List the server's newest jobs, newest first: id, state, submitted time (UTC), name, sweep");
  list->add_option("--state", ro.state, "Only jobs in this state (queued, running, succeeded, failed, cancelled)");
  list->add_option("--limit", ro.limit, "The newest this many")->capture_default_str()->check(CLI::Range(1, 1000000));
  list->add_flag("--json", ro.json, "One JSON document: {\"jobs\": [Job, ...]}, newest first");
  CLI::App* run = app.add_subcommand("run", "Submit a scenario, wait for it, print the summary (as simulate)");
  scenario_options(run);
  run->add_flag("--json", ro.json, "Print the whole Result as JSON");
  run->add_option("--csv", ro.csv_path, "Also write the samples as CSV");
  bool run_no_samples = false;
  run->add_flag("--no-samples", run_no_samples, "With --json: leave the samples out");
  run->add_option("--timeout", ro.wait_timeout, "Give up waiting after this many seconds (exit 3); 0: never")
      ->capture_default_str()->check(kSeconds);
  run->add_flag("--quiet", ro.quiet, "No progress bar");
  run->add_option("--expect", ro.expectations, expect_help);
  run->add_option("--junit", ro.junit_path, "Write the expectations as a JUnit XML report");
  run->add_flag("--strict", ro.strict, strict_help);
  run->add_option("--reference", ro.reference_path, reference_help);

  PlotOptions po;
  bool plot_local = false;
  CLI::App* plot = app.add_subcommand(
      "plot", "SVG/PNG figures of a run (arm motion, torques, H and the terms) or of a sweep/compare "
              "(impulse and peak torque against the swept value)");
  plot->add_option("SOURCE", po.source,
                   "A job id (fetched from the server), a scenario FILE (run on the server, or --local), "
                   "a RESULT.json (simulate/run/result --json) or a SWEEP.json (sweep/compare --json)")
      ->required();
  plot->add_option("-o,--out", po.out_dir, "Directory for the figures (created if needed)")->capture_default_str();
  plot->add_option("--name", po.name, "File name stem of the figures (default: the scenario's name, or the job id)");
  plot->add_option("--set", po.overrides, "Override a field of a scenario FILE: PATH=VALUE (repeatable)");
  plot->add_flag("--local", plot_local, "Run a scenario FILE in-process instead of on the server");
  plot->add_flag("--json", po.json, "Print the written files as JSON");
  plot_style_options(plot, po.style);

  CLI::App* health = app.add_subcommand("health", "Ask the server's grpc.health.v1 service: exit 0 if SERVING, 1 if not, 3 if unreachable");
  bool health_json = false;
  health->add_flag("--json", health_json, "Print {\"server\": ..., \"status\": ...} instead of a line");

  CiOptions co;
  CLI::App* ci = app.add_subcommand("ci", "Run a suite of scenarios with expectations; print a table, write JUnit");
  ci->add_option("SUITE", co.file, "Suite file: {name, cases: [{name, scenario, set: [...], expect: [...]}]}")
      ->required();
  ci->add_option("--junit", co.junit_path, "Write the JUnit XML report here");
  ci->add_flag("--local", co.local, "Run in-process instead of on the server");
  ci->add_option("--case-timeout", co.case_timeout,
                 "Stop a case still running after this many seconds: a JUnit <error type=\"timeout\"> (exit 1); "
                 "0: none")
      ->capture_default_str()->check(kSeconds);
  ci->add_flag("--strict", co.strict, "A case whose run carries a run-health warning is an error (exit 1)");
  ci->add_flag("--json", co.json, "Print the cases (result, summary, each expectation) as JSON instead of the table");

  WatchOptions wo;
  CLI::App* watch = app.add_subcommand("watch", "Follow jobs' live state over DDS (progress, H, kappa, terms, torque)");
  watch->add_option("JOB", wo.job_id, "Job id to follow until it ends");
  watch->add_flag("--all", wo.all, "Follow every job until interrupted (or --jobs / --timeout)");
  watch->add_flag("--raw", wo.raw, "One line per sample instead of a progress bar");
  watch->add_option("--csv", wo.csv_path, "Write every received sample as CSV");
  watch->add_option("--dds-domain", wo.domain, "DDS domain id (the server's --dds-domain)")
      ->envname("IMPACTSIM_DDS_DOMAIN")->capture_default_str();
  watch->add_flag("--best-effort", wo.best_effort, "Subscribe BEST_EFFORT (for a server with --dds-state-reliability best_effort)");
  watch->add_option("--jobs", wo.jobs, "With --all: exit once this many jobs have finished (while watching)")
      ->capture_default_str();
  watch->add_flag("--finished", wo.include_finished,
                  "With --all: also report, and count, jobs that had ended before watch started (their final "
                  "status, kept by DDS for late joiners)");
  watch->add_option("--timeout", wo.timeout, "Give up after this many seconds (exit 3); 0: never")
      ->capture_default_str()->check(kSeconds);
  watch->add_flag("--quiet", wo.quiet, "No progress bar or subscription message");
  watch->add_flag("--json", wo.json, "JSON Lines: one object per joint state received and one per job end");
  bool run_watch_flag = false;
  run->add_flag("--watch", run_watch_flag, "Follow the job's live state over DDS while it runs");
  run->add_option("--dds-domain", wo.domain, "DDS domain id for --watch")->envname("IMPACTSIM_DDS_DOMAIN");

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
  std::ostream& out = std::cout;
  std::ostream& err = std::cerr;
  // The TLS flags are checked by every command that reaches a server, before
  // it connects: a bad set is a usage error, not a plaintext channel.
  // (plot checks them only when its SOURCE needs the server.)
  auto tls_usable = [&](std::ostream& e) {
    std::string tls_error;
    if (check_tls(conn, tls_error)) return true;
    e << "error: " << tls_error << "\n";
    return false;
  };
  const bool remote = (*compare && !cmp_local) || (*sweep && !swp_local) || *submit || *status || *wait ||
                      *result || *cancel || *list || *health || (*ci && !co.local) || *run ||
                      (*watch && !wo.job_id.empty());  // watch JOB looks the job up on the server first
  if (remote && !tls_usable(err)) return kExitInvalidInput;
  const int code = [&]() -> int {
    if (*simulate) {
      sim.include_samples = !no_samples;
      return run_simulate(sim, out, err);
    }
    if (*eval) return run_eval(ev, out, err);
    if (*compare) return cmp_local ? run_compare(cmp, out, err) : run_remote_compare(conn, cmp, out, err);
    if (*sweep) return swp_local ? run_sweep(swp, out, err) : run_remote_sweep(conn, swp, out, err);
    if (*scenario) return run_print_default(default_json, out);
    if (*submit) return run_submit(conn, ro, out, err);
    if (*status) return run_status(conn, ro, out, err);
    if (*wait) return run_wait(conn, ro, out, err);
    if (*result) {
      ro.include_samples = !result_no_samples;
      return run_result(conn, ro, out, err);
    }
    if (*cancel) return run_cancel(conn, ro, out, err);
    if (*list) return run_list(conn, ro, out, err);
    if (*watch) {
      if (!wo.job_id.empty()) {
        // Ask the server first: an unknown id ends here, not after waiting on DDS forever.
        std::string why;
        switch (look_up_job(conn, wo.job_id, &why)) {
          case JobLookup::not_found:
            err << "error: no job " << wo.job_id << " on " << conn.server << "\n";
            return kExitInvalidInput;
          case JobLookup::refused:  // a missing or wrong token: not "no server"
            err << "error: " << conn.server << " refused to look up job " << wo.job_id << ": " << why << "\n";
            return kExitInvalidInput;
          case JobLookup::unreachable:
            if (!wo.quiet)
              err << "note: no server at " << conn.server << " to check job " << wo.job_id
                  << "; waiting for it on DDS" << (wo.timeout > 0 ? "" : " until interrupted (use --timeout)") << "\n";
            break;
          case JobLookup::found: break;
        }
      }
      return run_watch(wo, out, err);
    }
    if (*health) return run_health(conn, health_json, out, err);
    if (*plot) {
      return run_plot(
          po,
          [&](const std::string& id, v1::Result& r, std::ostream& e) {
            return tls_usable(e) ? remote_job_result(conn, id, r, e) : int(kExitInvalidInput);
          },
          [&](const v1::Scenario& s, v1::Result& r, std::ostream& e) {
            if (plot_local) return local_run_result(s, r, e);
            return tls_usable(e) ? remote_run_result(conn, s, r, e) : int(kExitInvalidInput);
          },
          out, err);
    }
    if (*ci) {
      ScenarioRunner runner;
      if (co.local) {
        runner = [](const v1::Scenario& proto, double timeout_s, v1::Summary& summary, std::string& error) {
          return run_local_case(proto, timeout_s, summary, error);
        };
      } else {
        runner = [&](const v1::Scenario& proto, double timeout_s, v1::Summary& summary, std::string& error) {
          return remote_summary(conn, proto, timeout_s, summary, error);
        };
      }
      return run_ci(co, runner, out, err);
    }
    if (*run) {
      ro.include_samples = !run_no_samples;
      if (!run_watch_flag) return run_remote(conn, ro, out, err);
      wo.timeout = ro.wait_timeout;
      wo.quiet = ro.quiet;
      return run_remote(conn, ro, out, err, [&](const std::string& job_id) {
        wo.job_id = job_id;
        return run_watch(wo, err, err);  // live lines on stderr; the summary on stdout
      });
    }
    return kExitInvalidInput;
  }();
  // What went to standard output, all of it (review: `--json > /dev/full`
  // exited 0 with nothing written).
  std::cout.flush();
  if (std::cout.fail()) {
    std::cerr << "error: cannot write standard output (a full disk, or a closed file)\n";
    return code == kExitOk || code == kExitExpectationFailed ? int(kExitInvalidInput) : code;
  }
  return code;
}
