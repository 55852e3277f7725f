// One job on a server, the pieces the remote commands share: a job's
// summary and exit code, timestamps, idempotency keys.
#include "remote_jobs.hpp"

#include <gtest/gtest.h>

#include <set>
#include <sstream>

#include "exit_codes.hpp"

namespace impactsim::client {
namespace {

TEST(RemoteJobs, AJobThatFailedWithoutASummaryReadsAsAFailedRun) {
  v1::Job job;
  job.set_state(v1::JOB_STATE_FAILED);
  job.set_error("interrupted: the server stopped while the job was running");
  const v1::Summary s = summary_of(job);
  EXPECT_EQ(s.end_reason(), v1::END_REASON_FAILED);
  EXPECT_EQ(s.failure().message(), job.error());
  EXPECT_EQ(job_exit(job), kExitJobFailed);
  job.set_state(v1::JOB_STATE_SUCCEEDED);
  job.mutable_summary()->set_end_reason(v1::END_REASON_IMPACT);
  EXPECT_EQ(summary_of(job).end_reason(), v1::END_REASON_IMPACT);
  EXPECT_EQ(job_exit(job), kExitOk);
}

TEST(RemoteJobs, StatesTimestampsAndKeys) {
  EXPECT_EQ(state_name(v1::JOB_STATE_RUNNING), "running");
  EXPECT_TRUE(terminal(v1::JOB_STATE_CANCELLED));
  EXPECT_FALSE(terminal(v1::JOB_STATE_QUEUED));
  EXPECT_EQ(timestamp(google::protobuf::Timestamp()), "-");
  google::protobuf::Timestamp t;
  t.set_seconds(1797370000);
  EXPECT_EQ(timestamp(t).size(), 20u);  // 2026-12-15T..:..:..Z
  EXPECT_EQ(timestamp(t).back(), 'Z');
  std::set<std::string> keys;
  for (int i = 0; i < 100; ++i) keys.insert(random_key());
  EXPECT_EQ(keys.size(), 100u);
}

// A job that lost runs with its server says how many; once it failed for
// them, its error says so instead.
TEST(RemoteJobs, AJobsLostRunsAreShown) {
  v1::Job job;
  job.set_job_id("s-00000001");
  job.set_state(v1::JOB_STATE_QUEUED);
  job.set_interrupted_runs(2);
  std::ostringstream out;
  print_job(job, false, out);
  EXPECT_EQ(out.str(), "s-00000001  queued  [2 interrupted run(s)]\n");
  job.set_state(v1::JOB_STATE_FAILED);
  job.set_error("interrupted: ...");
  out.str("");
  print_job(job, false, out);
  EXPECT_EQ(out.str(), "s-00000001  failed  (interrupted: ...)\n");
}

}  // namespace
}  // namespace impactsim::client
