// One job on a server, as the remote commands handle it: load and submit a
// scenario, follow it, fetch and print its result, and the small pieces
// they share.
#pragma once

#include <iosfwd>
#include <string>
#include <vector>

#include "batch.hpp"
#include "grpc_client.hpp"
#include "remote.hpp"

namespace impactsim::client {

std::string state_name(v1::JobState s);

// A finished job's summary; a job that FAILED without running to a summary
// (e.g. the server stopped) reads as a FAILED run, never as a run without an impact.
v1::Summary summary_of(const v1::Job& job);

// kExitOk for a SUCCEEDED job, kExitJobFailed otherwise.
int job_exit(const v1::Job& job);

std::string random_key();

// The joint count of a valid scenario (defaults applied).
int dof_of(const v1::Scenario& proto);

bool load(const std::string& file, const std::vector<std::string>& overrides, v1::Scenario& proto,
          std::ostream& err);

// The --expect of a batch parse and fit the base scenario's arm.
bool batch_expectations_fit(const BatchOptions& o, const v1::Scenario& base, std::ostream& err);

void print_job(const v1::Job& job, bool json, std::ostream& out);

// "2026-12-15T21:23:41Z", or "-" when unset.
std::string timestamp(const google::protobuf::Timestamp& t);

bool terminal(v1::JobState s);

// One line of `list`: id, state, submitted time, name and sweep, so that
// jobs of the same name are told apart.
void print_list_line(const v1::Job& job, int id_width, std::ostream& out);

void progress_bar(const v1::Job& job, std::ostream& err);

// Follows WatchJob until the job ends; false with an exit code on failure.
bool watch(Client& client, const std::string& job_id, double timeout, bool quiet, v1::Job& last,
           std::ostream& err, int& code);

bool fetch_result(Client& client, const std::string& job_id, bool samples, int every,
                  v1::Result& result, std::ostream& err, int& code);

// Submit, wait and fetch in two calls: GetResult waits for the job's end
// (GetResultRequest.wait), at most `timeout` s (0: no limit), then streams
// the result (every sample with `samples`; a transfer that the timeout cuts
// short is fetched again, and with no timeout the samples come by a second,
// bounded call). unsupported: a server older than the wait said the job has
// not finished (watch it, then fetch).
enum class WaitedResult { done, unsupported, failed };
WaitedResult wait_for_result(Client& client, const std::string& job_id, bool samples, double timeout,
                             v1::Result& result, std::ostream& err, int& code);

// The finished job's state its summary implies (as the server sets it).
v1::JobState state_of(const v1::Summary& summary);

int print_result(const v1::Result& result, const v1::Scenario* scenario, const RemoteOptions& o,
                 std::ostream& out, std::ostream& err);

bool submit(Client& client, const v1::Scenario& scenario, const std::string& key, v1::Job& job,
            std::ostream& err, int& code);

}  // namespace impactsim::client
