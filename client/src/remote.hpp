// Commands that talk to an impactsim-server over gRPC.
#pragma once

#include <chrono>
#include <functional>
#include <iosfwd>
#include <string>
#include <vector>

#include "impactsim/v1/result.pb.h"
#include "impactsim/v1/scenario.pb.h"
#include "ci.hpp"
#include "connection.hpp"
#include "local_commands.hpp"

namespace impactsim::client {

struct RemoteOptions {
  std::string file;
  std::vector<std::string> overrides;
  std::string job_id;
  std::string idempotency_key;
  bool json = false;
  std::string csv_path;
  bool include_samples = true;
  int sample_every = 1;
  double wait_timeout = 0;  // wait: give up after this many seconds (0: never)
  std::string state;        // list: filter
  int limit = 50;           // list: page size
  bool quiet = false;
  std::vector<std::string> expectations;  // run: --expect
  std::string junit_path;                 // run: --junit
  bool strict = false;                    // run, result: any run-health warning is exit 1
  std::string reference_path;             // run: --reference RESULT.json
  bool no_wait = false;                   // cancel: do not wait for the terminal state
  double cancel_wait = 5;                 // cancel: wait at most this long, s
};

int run_submit(const Connection& c, const RemoteOptions& o, std::ostream& out, std::ostream& err);
int run_status(const Connection& c, const RemoteOptions& o, std::ostream& out, std::ostream& err);
int run_wait(const Connection& c, const RemoteOptions& o, std::ostream& out, std::ostream& err);
int run_result(const Connection& c, const RemoteOptions& o, std::ostream& out, std::ostream& err);
int run_cancel(const Connection& c, const RemoteOptions& o, std::ostream& out, std::ostream& err);
int run_list(const Connection& c, const RemoteOptions& o, std::ostream& out, std::ostream& err);
// submit, wait, then print the same summary as `simulate`. With `follow`,
// the job is followed by it (e.g. over DDS) instead of WatchJob.
int run_remote(const Connection& c, const RemoteOptions& o, std::ostream& out, std::ostream& err,
               const std::function<int(const std::string& job_id)>& follow = nullptr);
// grpc.health.v1 Check: 0 SERVING, 1 NOT_SERVING (or unknown), 3 unreachable.
int run_health(const Connection& c, bool json, std::ostream& out, std::ostream& err);

// Runs one scenario on the server and returns its summary (impactctl ci);
// with timeout_s > 0 a job still running then is cancelled (timeout).
RunOutcome remote_summary(const Connection& c, const v1::Scenario& scenario, double timeout_s,
                          v1::Summary& summary, std::string& error);
// A finished job's whole result (samples and scenario included), and a
// scenario run on the server to its end: impactctl plot. Exit codes as
// exit_codes.hpp; the messages on `err`.
int remote_job_result(const Connection& c, const std::string& job_id, v1::Result& result,
                      std::ostream& err);
int remote_run_result(const Connection& c, const v1::Scenario& scenario, v1::Result& result,
                      std::ostream& err);
// Whether the server knows a job (impactctl watch JOB asks first, so that a
// mistyped id ends at once instead of waiting on DDS).
// refused: the server answered but would not say (a missing or wrong
// token): `why` is its answer.
enum class JobLookup { found, not_found, unreachable, refused };
JobLookup look_up_job(const Connection& c, const std::string& job_id, std::string* why = nullptr);

// How long impactctl waits before it asks again how a sweep stands: a
// quarter of the time the rate so far says is left, between 5 and 100 ms;
// while no point has finished, a quarter of the time waited so far, between
// 2 and 50 ms (a one-point sweep is read back at once, a sweep queued
// behind others is not polled hard).
std::chrono::milliseconds sweep_poll_interval(std::chrono::steady_clock::duration elapsed, int finished,
                                              int total);

// compare and sweep through the server (SubmitSweep / one job per variant).
int run_remote_compare(const Connection& c, const BatchOptions& o, std::ostream& out, std::ostream& err);
int run_remote_sweep(const Connection& c, const BatchOptions& o, std::ostream& out, std::ostream& err);

}  // namespace impactsim::client
