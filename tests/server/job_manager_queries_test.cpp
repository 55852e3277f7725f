// The job manager's read side (job_manager_queries.cpp): unknown ids,
// results before the end, pages oldest and newest first, waits for a
// change, results read back past the cache budget, scenarios read back
// from the store.
#include <gtest/gtest.h>
#include <sqlite3.h>

#include <google/protobuf/util/time_util.h>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <string>
#include <thread>
#include <vector>

#include "impactsim/schema/convert.hpp"
#include "job_manager.hpp"
#include "support/job_manager_fixtures.hpp"
#include "support/temp_dir.hpp"

namespace impactsim::server {
namespace {

using namespace std::chrono_literals;
using namespace manager_testing;

TEST_F(JobManagerTest, UnknownIdsAreNotFound) {
  ASSERT_NO_FATAL_FAILURE(start(options(1)));
  const std::string id = store_->server_id() + "-00000042";
  v1::Job job;
  std::shared_ptr<const v1::Result> result;
  v1::Sweep sweep;
  EXPECT_EQ(m().get(id, job).code, Code::not_found);
  EXPECT_EQ(m().cancel(id, job).code, Code::not_found);
  EXPECT_EQ(m().result(id, result).code, Code::not_found);
  EXPECT_EQ(m().get_sweep(id, sweep).code, Code::not_found);
  EXPECT_NE(m().get(id, job).message.find(id), std::string::npos);
  std::uint64_t version = 0;
  std::size_t impacts = 0;
  std::vector<v1::ImpactEvent> events;
  EXPECT_FALSE(m().wait_for_change(id, version, impacts, 0ms, job, events));
}

TEST_F(JobManagerTest, ResultBeforeFinishIsAPreconditionFailure) {
  ASSERT_NO_FATAL_FAILURE(start(options(1)));
  v1::Job running, queued;
  ASSERT_TRUE(m().submit(long_proto(), "", running).ok());
  ASSERT_EQ(wait_running(m(), running.job_id()).state(), v1::JOB_STATE_RUNNING);
  ASSERT_TRUE(m().submit(paper_proto(core::Preset::baseline), "", queued).ok());
  std::shared_ptr<const v1::Result> result;
  const Status r1 = m().result(running.job_id(), result);
  EXPECT_EQ(r1.code, Code::failed_precondition);
  EXPECT_NE(r1.message.find("running"), std::string::npos) << r1.message;
  const Status r2 = m().result(queued.job_id(), result);
  EXPECT_EQ(r2.code, Code::failed_precondition);
  EXPECT_NE(r2.message.find("queued"), std::string::npos) << r2.message;
  EXPECT_EQ(result, nullptr);
  v1::Job c;
  ASSERT_TRUE(m().cancel(running.job_id(), c).ok());
  // The queued one then runs to the end.
  EXPECT_EQ(wait_terminal(m(), queued.job_id()).state(), v1::JOB_STATE_SUCCEEDED);
  EXPECT_TRUE(m().result(queued.job_id(), result).ok());
}

TEST_F(JobManagerTest, ListFiltersByStateAndPagesOldestFirst) {
  ASSERT_NO_FATAL_FAILURE(start(options(1)));
  // One running, then four queued behind it; two of those cancelled.
  std::vector<std::string> ids;
  v1::Job job;
  ASSERT_TRUE(m().submit(long_proto(), "", job).ok());
  ids.push_back(job.job_id());
  ASSERT_EQ(wait_running(m(), ids[0]).state(), v1::JOB_STATE_RUNNING);
  for (int i = 0; i < 4; ++i) {
    ASSERT_TRUE(m().submit(paper_proto(core::Preset::baseline), "", job).ok());
    ids.push_back(job.job_id());
  }
  ASSERT_TRUE(m().cancel(ids[2], job).ok());
  ASSERT_TRUE(m().cancel(ids[4], job).ok());

  auto list_ids = [&](v1::JobState state) {
    v1::ListJobsResponse r;
    const Status st = m().list(state, 0, "", r);
    EXPECT_TRUE(st.ok()) << dump(st);
    EXPECT_TRUE(r.next_page_token().empty());
    std::vector<std::string> out;
    for (const auto& j : r.jobs()) {
      EXPECT_EQ(j.state(), state == v1::JOB_STATE_UNSPECIFIED ? j.state() : state);
      out.push_back(j.job_id());
    }
    return out;
  };
  EXPECT_EQ(list_ids(v1::JOB_STATE_RUNNING), std::vector<std::string>({ids[0]}));
  EXPECT_EQ(list_ids(v1::JOB_STATE_QUEUED), std::vector<std::string>({ids[1], ids[3]}));
  EXPECT_EQ(list_ids(v1::JOB_STATE_CANCELLED), std::vector<std::string>({ids[2], ids[4]}));
  EXPECT_TRUE(list_ids(v1::JOB_STATE_SUCCEEDED).empty());
  EXPECT_EQ(list_ids(v1::JOB_STATE_UNSPECIFIED), ids);

  // Pages of 2 over the 5: 2, 2, 1, oldest first, no token after the last.
  std::vector<std::string> paged;
  std::vector<int> sizes;
  std::string token;
  for (int page = 0; page < 10; ++page) {
    v1::ListJobsResponse r;
    const Status st = m().list(v1::JOB_STATE_UNSPECIFIED, 2, token, r);
    ASSERT_TRUE(st.ok()) << dump(st);
    sizes.push_back(r.jobs_size());
    for (const auto& j : r.jobs()) {
      paged.push_back(j.job_id());
      EXPECT_FALSE(j.has_summary());
    }
    token = r.next_page_token();
    if (token.empty()) break;
  }
  EXPECT_EQ(sizes, std::vector<int>({2, 2, 1}));
  EXPECT_EQ(paged, ids);

  // A filtered page: the queued ones, one per page.
  v1::ListJobsResponse q1, q2;
  ASSERT_TRUE(m().list(v1::JOB_STATE_QUEUED, 1, "", q1).ok());
  ASSERT_EQ(q1.jobs_size(), 1);
  EXPECT_EQ(q1.jobs(0).job_id(), ids[1]);
  ASSERT_FALSE(q1.next_page_token().empty());
  ASSERT_TRUE(m().list(v1::JOB_STATE_QUEUED, 1, q1.next_page_token(), q2).ok());
  ASSERT_EQ(q2.jobs_size(), 1);
  EXPECT_EQ(q2.jobs(0).job_id(), ids[3]);
  EXPECT_TRUE(q2.next_page_token().empty());

  // Bad requests name their field.
  v1::ListJobsResponse bad;
  // Too large a page is capped, and the reply says so.
  ASSERT_TRUE(m().list(v1::JOB_STATE_UNSPECIFIED, 1001, "", bad).ok());
  EXPECT_EQ(bad.page_size(), 1000);
  bad.Clear();
  ASSERT_TRUE(m().list(v1::JOB_STATE_UNSPECIFIED, 0, "", bad).ok());
  EXPECT_EQ(bad.page_size(), 50);
  EXPECT_TRUE(has_issue(m().list(v1::JOB_STATE_UNSPECIFIED, -1, "", bad), "page_size"));
  EXPECT_TRUE(has_issue(m().list(v1::JOB_STATE_UNSPECIFIED, 2, "abc", bad), "page_token"));
  // Only the digits list() writes: no sign, space or number past int64.
  for (const char* token : {"+1", " 1", "1 ", "-1", "99999999999999999999", "1.0"})
    EXPECT_TRUE(has_issue(m().list(v1::JOB_STATE_UNSPECIFIED, 2, token, bad), "page_token")) << token;
  EXPECT_TRUE(has_issue(m().list(static_cast<v1::JobState>(99), 2, "", bad), "state"));

  ASSERT_TRUE(m().cancel(ids[0], job).ok());
  ASSERT_EQ(wait_terminal(m(), ids[0]).state(), v1::JOB_STATE_CANCELLED);
}

TEST_F(JobManagerTest, WaitForChangeReturnsANewVersion) {
  ASSERT_NO_FATAL_FAILURE(start(options(1)));
  v1::Job running, queued, job;
  ASSERT_TRUE(m().submit(long_proto(), "", running).ok());
  ASSERT_EQ(wait_running(m(), running.job_id()).state(), v1::JOB_STATE_RUNNING);
  ASSERT_TRUE(m().submit(paper_proto(core::Preset::baseline), "", queued).ok());

  // The current version of the queued job.
  std::uint64_t version = 0;
  std::size_t impacts = 0;
  std::vector<v1::ImpactEvent> events;
  ASSERT_TRUE(m().wait_for_change(queued.job_id(), version, impacts, 0ms, job, events));
  ASSERT_NE(version, 0u);
  EXPECT_EQ(job.state(), v1::JOB_STATE_QUEUED);
  // Nothing happens to it: the wait times out with the same version.
  const std::uint64_t queued_version = version;
  ASSERT_TRUE(m().wait_for_change(queued.job_id(), version, impacts, 20ms, job, events));
  EXPECT_EQ(version, queued_version);
  EXPECT_EQ(job.state(), v1::JOB_STATE_QUEUED);

  // A watcher on another thread wakes when it is cancelled.
  std::atomic<bool> woke{false};
  std::uint64_t seen_version = queued_version;
  v1::Job seen;
  std::thread watcher([&] {
    std::size_t n = 0;
    std::vector<v1::ImpactEvent> ev;
    woke = m().wait_for_change(queued.job_id(), seen_version, n, kPatience, seen, ev);
  });
  // Cancel once the watcher is (very likely) waiting; either way it must see
  // a version after queued_version.
  std::this_thread::sleep_for(10ms);
  v1::Job c;
  ASSERT_TRUE(m().cancel(queued.job_id(), c).ok());
  watcher.join();
  EXPECT_TRUE(woke);
  EXPECT_NE(seen_version, queued_version);
  EXPECT_EQ(seen.state(), v1::JOB_STATE_CANCELLED);

  // A running job changes by itself (progress).
  std::uint64_t rv = 0;
  ASSERT_TRUE(m().wait_for_change(running.job_id(), rv, impacts, 0ms, job, events));
  const std::uint64_t before = rv;
  ASSERT_TRUE(m().wait_for_change(running.job_id(), rv, impacts, kPatience, job, events));
  EXPECT_NE(rv, before);
  ASSERT_TRUE(m().cancel(running.job_id(), c).ok());
  // Watch it to the end.
  for (int i = 0; i < 100000 && !terminal(job.state()); ++i)
    ASSERT_TRUE(m().wait_for_change(running.job_id(), rv, impacts, kPatience, job, events));
  EXPECT_EQ(job.state(), v1::JOB_STATE_CANCELLED);
}

TEST_F(JobManagerTest, WaitForChangeDeliversImpactsOnce) {
  ASSERT_NO_FATAL_FAILURE(start(options(1)));
  const core::Result expected = core::simulate(core::paper_scenario(core::Preset::baseline));
  v1::Job job;
  ASSERT_TRUE(m().submit(paper_proto(core::Preset::baseline), "", job).ok());
  // Watch from the start until it is finished, collecting impacts.
  std::uint64_t version = 0;
  std::size_t seen = 0;
  std::vector<v1::ImpactEvent> events;
  for (int i = 0; i < 100000 && !terminal(job.state()); ++i)
    ASSERT_TRUE(m().wait_for_change(job.job_id(), version, seen, kPatience, job, events));
  ASSERT_EQ(job.state(), v1::JOB_STATE_SUCCEEDED);
  ASSERT_EQ(events.size(), 1u);
  EXPECT_EQ(seen, 1u);
  EXPECT_EQ(events[0].impulse(), expected.summary.first_impact->impulse);
  // Nothing new after that.
  events.clear();
  ASSERT_TRUE(m().wait_for_change(job.job_id(), version, seen, 0ms, job, events));
  EXPECT_TRUE(events.empty());
  // From scratch, the impact again.
  std::uint64_t v0 = 0;
  std::size_t s0 = 0;
  ASSERT_TRUE(m().wait_for_change(job.job_id(), v0, s0, 0ms, job, events));
  EXPECT_EQ(events.size(), 1u);
}

// A rebounding run's impacts are handed out at most max_new_impacts a call,
// each once, in order (a stream that is behind holds that many).
TEST_F(JobManagerTest, WaitForChangeHandsOutAtMostTheImpactsAskedFor) {
  ASSERT_NO_FATAL_FAILURE(start(options(1)));
  core::Scenario s = core::paper_scenario(core::Preset::baseline);
  s.simulation.on_impact = core::OnImpact::rebound;
  s.walls[0].restitution = 1.0;
  s.simulation.contact_speed = 1e-12;
  s.simulation.duration = 3.0;
  s.simulation.max_impacts = 150;
  v1::Job job;
  ASSERT_TRUE(m().submit(schema::to_proto(s), "", job).ok());
  std::uint64_t version = 0;
  std::size_t seen = 0;
  std::vector<v1::ImpactEvent> events;
  for (int i = 0; i < 100000 && !terminal(job.state()); ++i)
    ASSERT_TRUE(m().wait_for_change(job.job_id(), version, seen, kPatience, job, events, 0));
  ASSERT_EQ(job.state(), v1::JOB_STATE_SUCCEEDED);
  EXPECT_TRUE(events.empty());
  EXPECT_EQ(seen, 0u);
  std::vector<v1::ImpactEvent> all;
  for (int call = 0; call < 10; ++call) {
    events.clear();
    ASSERT_TRUE(m().wait_for_change(job.job_id(), version, seen, 0ms, job, events, 64));
    EXPECT_EQ(events.size(), std::min<std::size_t>(64, 150 - all.size())) << call;
    all.insert(all.end(), events.begin(), events.end());
    EXPECT_EQ(seen, all.size());
  }
  ASSERT_EQ(all.size(), 150u);
  for (std::size_t i = 1; i < all.size(); ++i) EXPECT_LT(all[i - 1].time(), all[i].time()) << i;
}

// ---------------------------------------------------------------- memory budget (issue 12)

TEST_F(JobManagerTest, ResultsPastTheCacheBudgetAreReadBackOnceAndShared) {
  JobManagerOptions o = options(1);
  o.result_cache_bytes = 0;  // nothing stays in memory once persisted
  start(o);
  v1::Job job;
  ASSERT_TRUE(m().submit(paper_proto(core::Preset::baseline), "", job).ok());
  ASSERT_EQ(wait_terminal(m(), job.job_id()).state(), v1::JOB_STATE_SUCCEEDED);
  std::shared_ptr<const v1::Result> a, b;
  // The store write and its eviction follow the terminal state: wait for both.
  for (int i = 0; i < 500; ++i) {
    ASSERT_TRUE(m().result(job.job_id(), a).ok());
    if (a.use_count() == 1) break;  // ours alone: read back from the store
    a.reset();
    std::this_thread::sleep_for(5ms);
  }
  ASSERT_TRUE(a);
  EXPECT_EQ(a.use_count(), 1) << "evicted from memory after it was persisted";
  ASSERT_TRUE(m().result(job.job_id(), b).ok());
  EXPECT_EQ(a.get(), b.get()) << "a second reader shares the first one's copy";
  EXPECT_GT(schema::rows(b->columns()), 1000);
  a.reset();
  b.reset();
  ASSERT_TRUE(m().result(job.job_id(), a).ok());  // read again once nobody holds it
  EXPECT_EQ(a.use_count(), 1);
}

// The result cache's bound counts the memory its results take, which for a
// summary's result is about twice its serialized bytes (what --retain-bytes
// counts): with room for 5.5 results' memory it holds 5.
TEST_F(JobManagerTest, TheResultCacheCountsTheMemoryOfItsResults) {
  v1::Scenario summary = paper_proto(core::Preset::baseline);
  summary.mutable_simulation()->set_sample_every(1000);
  auto run = [&](int jobs) {
    for (int i = 0; i < jobs; ++i) {
      v1::Job job;
      ASSERT_TRUE(m().submit(summary, "", job).ok());
      ASSERT_EQ(wait_terminal(m(), job.job_id()).state(), v1::JOB_STATE_SUCCEEDED);
    }
    // The last end's write, then its place in the cache.
    for (int i = 0; i < 6000 && m().retained_bytes() == 0; ++i) std::this_thread::sleep_for(10ms);
  };
  JobManagerOptions o = options(1);
  start(o);
  ASSERT_NO_FATAL_FAILURE(run(1));
  for (int i = 0; i < 6000 && m().cached_results() == 0; ++i) std::this_thread::sleep_for(10ms);
  ASSERT_EQ(m().cached_results(), 1u);
  const std::size_t one = m().cached_result_bytes();
  EXPECT_GT(one, m().retained_bytes() + m().retained_bytes() / 2) << "its memory, not its serialized bytes";
  o.result_cache_bytes = 5 * one + one / 2;
  start(o);
  ASSERT_NO_FATAL_FAILURE(run(12));
  for (int i = 0; i < 6000 && m().cached_results() < 5; ++i) std::this_thread::sleep_for(10ms);
  EXPECT_EQ(m().cached_results(), 5u);
  EXPECT_LE(m().cached_result_bytes(), o.result_cache_bytes);
}

// A manager on a SQLite file store with its result cache off, and the
// paper's baseline run on it and read back until its result comes from the
// store, not from memory.
class ResultFromTheStore : public ::testing::Test {
 protected:
  void SetUp() override {
    path = dir.file("jobs.db");
    store = open_store(path);
    ASSERT_NE(store, nullptr);
    JobManagerOptions o = options(1);
    o.result_cache_bytes = 0;  // every result read from the store
    m = std::make_unique<JobManager>(*store, o);
    m->start();
    ASSERT_TRUE(m->submit(paper_proto(core::Preset::baseline), "", job).ok());
    ASSERT_EQ(wait_terminal(*m, job.job_id()).state(), v1::JOB_STATE_SUCCEEDED);
    for (int i = 0; i < 500; ++i) {  // its eviction from memory follows the terminal state
      ASSERT_TRUE(m->result(job.job_id(), r).ok());
      if (r.use_count() == 1) break;
      r.reset();
      std::this_thread::sleep_for(5ms);
    }
    ASSERT_EQ(r.use_count(), 1) << "read from the store";
  }
  impactsim::testing::TempDir dir;
  std::string path;
  std::unique_ptr<JobStore> store;
  std::unique_ptr<JobManager> m;
  v1::Job job;
  std::shared_ptr<const v1::Result> r;
};

// A finished job whose result the store does not give back (its row gone
// behind the store's back: as a read error would) is UNAVAILABLE, naming
// the store, and never an empty result.
TEST_F(ResultFromTheStore, AResultTheStoreDoesNotGiveBackIsAnErrorNotAnEmptyResult) {
  EXPECT_GT(schema::rows(r->columns()), 1000);
  r.reset();
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  const std::string del = "DELETE FROM result_files WHERE job_id = '" + job.job_id() + "'";  // a big result's row
  EXPECT_EQ(sqlite3_exec(db, del.c_str(), nullptr, nullptr, nullptr), SQLITE_OK);
  EXPECT_EQ(sqlite3_changes(db), 1);
  sqlite3_close(db);
  const Status st = m->result(job.job_id(), r);
  EXPECT_EQ(st.code, Code::unavailable) << dump(st);
  EXPECT_EQ(st.message.rfind("the job store could not give the result of job ", 0), 0u) << st.message;
  EXPECT_FALSE(r) << "no result, not an empty one";
}

// A result whose file went behind the store's back is DATA_LOSS, naming
// the file: lost, not absent, not empty.
TEST_F(ResultFromTheStore, AResultWhoseFileIsGoneIsDataLossNamingTheFile) {
  r.reset();
  std::vector<std::string> files;
  for (const auto& e : std::filesystem::directory_iterator(path + ".results"))
    if (e.path().extension() == ".result") files.push_back(e.path().string());
  ASSERT_EQ(files.size(), 1u);
  std::filesystem::remove(files[0]);
  const Status st = m->result(job.job_id(), r);
  EXPECT_EQ(st.code, Code::data_loss) << dump(st);
  EXPECT_NE(st.message.find("is in the store but damaged (its file " + files[0] + " is missing): it is lost"),
            std::string::npos)
      << st.message;
  EXPECT_FALSE(r);
}

TEST_F(JobManagerTest, FinishedJobsGiveTheirScenarioBackAndReadItFromTheStore) {
  JobManagerOptions o = options(1);
  start(o);
  std::vector<std::string> ids;
  for (int i = 0; i < 5; ++i) {
    v1::Job job;
    v1::Scenario s = paper_proto(core::Preset::baseline);
    s.set_name("scenario-" + std::to_string(i));
    ASSERT_TRUE(m().submit(s, "", job).ok());
    ids.push_back(job.job_id());
  }
  for (const auto& id : ids) ASSERT_EQ(wait_terminal(m(), id).state(), v1::JOB_STATE_SUCCEEDED);
  // The terminal write is committed after the state is visible: wait for it.
  for (int i = 0; i < 6000 && m().scenarios_in_memory() != 0; ++i) std::this_thread::sleep_for(10ms);
  EXPECT_EQ(m().scenarios_in_memory(), 0u);
  for (int i = 0; i < 5; ++i) {
    v1::Scenario s;
    ASSERT_TRUE(m().scenario(ids[i], s).ok());
    EXPECT_EQ(s.name(), "scenario-" + std::to_string(i)) << "read back from the store";
  }
  // An unfinished job keeps its own.
  v1::Job running;
  ASSERT_TRUE(m().submit(long_proto(), "", running).ok());
  EXPECT_EQ(m().scenarios_in_memory(), 1u);
  ASSERT_TRUE(m().cancel(running.job_id(), running).ok());
}

TEST_F(JobManagerTest, ListPagesNewestFirstOnRequest) {
  start(options(1));
  std::vector<std::string> ids;
  for (int i = 0; i < 5; ++i) {
    v1::Job job;
    ASSERT_TRUE(m().submit(paper_proto(core::Preset::baseline), "", job).ok());
    ids.push_back(job.job_id());
  }
  std::vector<std::string> seen;
  std::string token;
  do {
    v1::ListJobsResponse page;
    ASSERT_TRUE(m().list(v1::JOB_STATE_UNSPECIFIED, 2, token, page, /*newest_first=*/true).ok());
    EXPECT_LE(page.jobs_size(), 2);
    for (const auto& j : page.jobs()) seen.push_back(j.job_id());
    token = page.next_page_token();
  } while (!token.empty());
  EXPECT_EQ(seen, std::vector<std::string>(ids.rbegin(), ids.rend()));
}

}  // namespace
}  // namespace impactsim::server
