// Live state end to end: a real impactsim-server publishing over DDS and a
// separate subscriber process (impactctl watch), on a DDS domain of the
// test's own, loopback only.
#include <sys/prctl.h>
#include <gtest/gtest.h>
#include <grpcpp/grpcpp.h>
#include <yaml-cpp/yaml.h>

#include <fstream>
#include <map>
#include <sstream>
#include <thread>

#include "impactsim/core/simulate.hpp"
#include "impactsim/dds/live_state.hpp"
#include "impactsim/schema/convert.hpp"
#include "impactsim/v1/service.grpc.pb.h"
#include "support/dds_domain.hpp"
#include "support/process.hpp"
#include "support/server_process.hpp"

namespace impactsim {
namespace {

using namespace std::chrono_literals;
using testing::ServerProcess;

const std::string kServer = IMPACTSIM_SERVER_PATH;
const std::string kCtl = IMPACTCTL_PATH;

using testing::reserve_dds_domain;

// A background `impactctl watch` process: stdout and stderr in files.
class Watcher {
 public:
  Watcher(const std::string& dir, const std::string& args) {
    out_ = dir + "/watch.out";
    err_ = dir + "/watch.err";
    const pid_t test_pid = getpid();
    pid_ = fork();
    if (pid_ == 0) {
      prctl(PR_SET_PDEATHSIG, SIGKILL);  // dies with the test, however it ends
      if (getppid() != test_pid) _exit(126);
      const std::string cmd = "exec " + kCtl + " watch " + args + " > " + out_ + " 2> " + err_;
      execl("/bin/sh", "sh", "-c", cmd.c_str(), nullptr);
      _exit(127);
    }
  }
  ~Watcher() { kill(SIGKILL); }
  // Waits (bounded) until the subscription has matched the server's writers.
  bool ready() {
    for (int i = 0; i < 1500; ++i) {
      if (read(err_).find("publisher(s) matched") != std::string::npos) {
        std::this_thread::sleep_for(300ms);  // and the writers have matched it back
        return true;
      }
      std::this_thread::sleep_for(20ms);
    }
    return false;
  }
  int wait_exit() {
    int status = 0;
    if (pid_ > 0) waitpid(pid_, &status, 0);
    pid_ = -1;
    return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  }
  void kill(int sig) {
    if (pid_ > 0) {
      ::kill(pid_, sig);
      wait_exit();
    }
  }
  std::string out() const { return read(out_); }
  std::string err() const { return read(err_); }

 private:
  static std::string read(const std::string& path) {
    std::ifstream in(path);
    std::stringstream ss;
    ss << in.rdbuf();
    return ss.str();
  }
  std::string out_, err_;
  pid_t pid_ = -1;
};

class Live : public ::testing::Test {
 protected:
  void start(int domain, std::vector<std::string> extra = {}) {
    domain_ = domain;
    dir_ = testing::make_temp_dir();
    std::vector<std::string> args = {"--dds-domain", std::to_string(domain)};
    args.insert(args.end(), extra.begin(), extra.end());
    server_ = std::make_unique<ServerProcess>(kServer, dir_, args);
    ASSERT_TRUE(server_->started()) << server_->log();
    stub_ = v1::Simulation::NewStub(grpc::CreateChannel(server_->address(), grpc::InsecureChannelCredentials()));
  }
  void TearDown() override {
    server_.reset();
    if (!dir_.empty()) std::filesystem::remove_all(dir_);
  }
  std::string watch_args(const std::string& rest) {
    return "--dds-domain " + std::to_string(domain_) + " --timeout 120 " + rest;
  }
  std::string submit(v1::Scenario s) {
    grpc::ClientContext c;
    v1::SubmitScenarioRequest req;
    *req.mutable_scenario() = std::move(s);
    v1::Job job;
    EXPECT_TRUE(stub_->SubmitScenario(&c, req, &job).ok());
    return job.job_id();
  }
  v1::Result result(const std::string& id) {
    for (int i = 0; i < 6000; ++i) {  // until finished (bounded)
      grpc::ClientContext c;
      v1::GetJobRequest g;
      g.set_job_id(id);
      v1::Job job;
      stub_->GetJob(&c, g, &job);
      if (job.state() >= v1::JOB_STATE_SUCCEEDED) break;
      std::this_thread::sleep_for(20ms);
    }
    grpc::ClientContext c;
    v1::GetResultRequest req;
    req.set_job_id(id);
    req.set_include_samples(true);
    auto reader = stub_->GetResult(&c, req);
    v1::ResultChunk chunk;
    v1::Result r;
    while (reader->Read(&chunk)) {
      if (chunk.has_summary()) *r.mutable_summary() = chunk.summary();
      if (chunk.has_samples()) schema::append_samples(chunk.samples(), r);
    }
    EXPECT_TRUE(reader->Finish().ok());
    return r;
  }

  int domain_ = 0;
  std::string dir_;
  std::unique_ptr<ServerProcess> server_;
  std::unique_ptr<v1::Simulation::Stub> stub_;
};

v1::Scenario paper(core::Preset p, int publish_every = 1) {
  v1::Scenario s = schema::to_proto(core::paper_scenario(p));
  s.mutable_stream()->set_publish_every(publish_every);
  return s;
}

struct CsvRow {
  std::int64_t index;
  double t;
  std::string theta, tau;
};

// job id → rows, from `impactctl watch --csv`.
std::map<std::string, std::vector<CsvRow>> parse_watch_csv(const std::string& path) {
  std::map<std::string, std::vector<CsvRow>> rows;
  std::ifstream in(path);
  std::string line;
  std::getline(in, line);  // header
  while (std::getline(in, line)) {
    std::vector<std::string> f;
    std::stringstream ss(line);
    std::string cell;
    while (std::getline(ss, cell, ',')) f.push_back(cell);
    if (f.size() < 7) continue;
    rows[f[0]].push_back({std::stoll(f[1]), std::stod(f[2]), f[4], f[6]});
  }
  return rows;
}

std::string joined(const google::protobuf::RepeatedField<double>& v) {
  std::string s;
  char buf[32];
  for (int i = 0; i < v.size(); ++i) {
    std::snprintf(buf, sizeof buf, "%.17g", v[i]);
    s += (i ? ";" : "") + std::string(buf);
  }
  return s;
}

std::string joined_vec(const std::vector<double>& v) {
  google::protobuf::RepeatedField<double> f(v.begin(), v.end());
  return joined(f);
}

TEST_F(Live, ReliableStreamDeliversEverySampleOnceInOrderEqualToTheStoredResult) {
  start(reserve_dds_domain());
  Watcher w(dir_, watch_args("--all --jobs 1 --quiet --csv " + dir_ + "/samples.csv"));
  // --quiet hides the ready message; use a second, chatty watcher to know when DDS matched.
  std::filesystem::create_directories(dir_ + "/probe");
  Watcher probe(dir_ + "/probe", watch_args("--all --jobs 1"));
  ASSERT_TRUE(probe.ready()) << probe.err();
  const std::string id = submit(paper(core::Preset::proposed, 1));
  EXPECT_EQ(w.wait_exit(), 0) << w.err();
  const v1::Result r = result(id);
  const auto rows = parse_watch_csv(dir_ + "/samples.csv");
  ASSERT_EQ(rows.count(id), 1u) << w.out();
  const auto& got = rows.at(id);
  ASSERT_EQ(static_cast<int>(got.size()), r.samples_size());
  for (int i = 0; i < r.samples_size(); ++i) {
    ASSERT_EQ(got[i].index, i);
    EXPECT_EQ(got[i].t, r.samples(i).t());
    EXPECT_EQ(got[i].theta, joined(r.samples(i).theta())) << i;
    EXPECT_EQ(got[i].tau, joined(r.samples(i).tau())) << i;
  }
  EXPECT_NE(w.out().find(id + " succeeded (impact)"), std::string::npos) << w.out();
}

TEST_F(Live, JsonLinesCarryEveryStateAndTheEnd) {
  start(reserve_dds_domain());
  Watcher w(dir_, watch_args("--all --jobs 1 --json"));
  ASSERT_TRUE(w.ready()) << w.err();
  const std::string id = submit(paper(core::Preset::baseline, 1));
  EXPECT_EQ(w.wait_exit(), 0) << w.err();
  const v1::Result r = result(id);
  std::istringstream lines(w.out());
  std::string line;
  int states = 0, ends = 0;
  while (std::getline(lines, line)) {
    YAML::Node j;
    ASSERT_NO_THROW(j = YAML::Load(line)) << line;  // JSON is YAML
    ASSERT_TRUE(j.IsMap()) << line;
    EXPECT_EQ(j["job_id"].as<std::string>(), id);
    if (j["type"].as<std::string>() == "state") {
      ASSERT_LT(states, r.samples_size());
      EXPECT_EQ(j["sample_index"].as<int>(), states);
      EXPECT_EQ(j["t"].as<double>(), r.samples(states).t());
      EXPECT_EQ(j["tau"].size(), 3u);
      ++states;
    } else {
      EXPECT_EQ(j["type"].as<std::string>(), "end");
      EXPECT_EQ(j["state"].as<std::string>(), "succeeded");
      EXPECT_EQ(j["end_reason"].as<std::string>(), "impact");
      EXPECT_NEAR(j["impulse"].as<double>(), 135.351, 0.001);
      EXPECT_EQ(j["states_received"].as<int>(), r.samples_size());
      // The same torque window as the summary's (issue 15).
      ASSERT_EQ(j["peak_abs_tau"].size(), 3u) << line;
      for (int k = 0; k < 3; ++k) EXPECT_EQ(j["peak_abs_tau"][k].as<double>(), r.summary().peak_abs_tau(k));
      ++ends;
    }
  }
  EXPECT_EQ(states, r.samples_size());
  EXPECT_EQ(ends, 1);
}

TEST_F(Live, ALateSubscriberReceivesTheFinalStatusOfFinishedJobs) {
  start(reserve_dds_domain());
  const std::string a = submit(paper(core::Preset::baseline));
  const std::string b = submit(paper(core::Preset::min_norm));
  result(a);
  result(b);
  Watcher late(dir_, watch_args("--all --finished --jobs 2 --quiet"));
  EXPECT_EQ(late.wait_exit(), 0) << late.err();
  EXPECT_NE(late.out().find(a + " succeeded (impact): impact at t = 1.183492 s, impulse 135.351"), std::string::npos)
      << late.out();
  EXPECT_NE(late.out().find(b + " succeeded (impact)"), std::string::npos) << late.out();
}

TEST_F(Live, ConcurrentJobsStayApartByKey) {
  start(reserve_dds_domain());
  Watcher w(dir_, watch_args("--all --jobs 2 --csv " + dir_ + "/both.csv"));
  ASSERT_TRUE(w.ready()) << w.err();
  const std::string a = submit(paper(core::Preset::baseline, 1));
  const std::string b = submit(paper(core::Preset::proposed, 1));
  EXPECT_EQ(w.wait_exit(), 0) << w.err();
  const auto rows = parse_watch_csv(dir_ + "/both.csv");
  for (const std::string& id : {a, b}) {
    const v1::Result r = result(id);
    ASSERT_EQ(rows.count(id), 1u);
    ASSERT_EQ(static_cast<int>(rows.at(id).size()), r.samples_size()) << id;
    for (int i = 0; i < r.samples_size(); i += 97)
      EXPECT_EQ(rows.at(id)[i].tau, joined(r.samples(i).tau())) << id << " " << i;
  }
}

TEST_F(Live, KillingASubscriberMidStreamChangesNothingForTheJob) {
  start(reserve_dds_domain());
  Watcher w(dir_, watch_args("--all --raw"));
  ASSERT_TRUE(w.ready()) << w.err();
  // Paced at half real time: long enough to kill the subscriber mid-stream.
  v1::Scenario s = paper(core::Preset::baseline, 1);
  s.mutable_stream()->set_realtime_factor(2.0);
  const std::string id = submit(s);
  for (int i = 0; i < 1500 && w.out().find(id + " 100 ") == std::string::npos; ++i)
    std::this_thread::sleep_for(20ms);
  ASSERT_NE(w.out().find(id + " 100 "), std::string::npos) << "samples were arriving";
  w.kill(SIGKILL);
  const v1::Result r = result(id);
  EXPECT_EQ(r.summary().end_reason(), v1::END_REASON_IMPACT);
  EXPECT_NEAR(r.summary().first_impact().impulse(), 135.351, 0.001);
  EXPECT_EQ(submit(paper(core::Preset::min_norm)).empty(), false) << "the server still serves";
}

TEST_F(Live, DisabledStreamStillPublishesStatus) {
  start(reserve_dds_domain());
  Watcher w(dir_, watch_args("--all --jobs 1 --raw"));
  ASSERT_TRUE(w.ready()) << w.err();
  v1::Scenario s = paper(core::Preset::baseline);
  s.mutable_stream()->set_enabled(false);
  const std::string id = submit(s);
  EXPECT_EQ(w.wait_exit(), 0);
  EXPECT_EQ(w.out().find(id + " 0 t="), std::string::npos) << "no samples";
  EXPECT_NE(w.out().find(id + " succeeded"), std::string::npos);
}

TEST_F(Live, Ros2JointStatesArriveWithTheirTopicTypeAndNames) {
  start(reserve_dds_domain());
  dds::Options o;
  o.domain = domain_;
  o.ros_reader = true;
  std::string error;
  auto sub = dds::Subscriber::create(o, error);  // this test process is the ROS-side subscriber
  ASSERT_TRUE(sub) << error;
  for (int i = 0; i < 500 && sub->matched_publishers() == 0; ++i) sub->wait(20ms);
  ASSERT_GT(sub->matched_publishers(), 0);
  std::this_thread::sleep_for(300ms);
  const std::string id = submit(paper(core::Preset::baseline, 1));
  const v1::Result r = result(id);
  std::vector<dds::StateRecord> ros;
  for (int i = 0; i < 200 && static_cast<int>(ros.size()) < r.samples_size(); ++i) {
    sub->wait(20ms);
    for (auto& s : sub->take_ros_states()) ros.push_back(std::move(s));
    sub->take_states();
    sub->take_statuses();
  }
  // The reader of type sensor_msgs::msg::dds_::JointState_ on topic
  // rt/impactsim/joint_states matched and received the job's samples.
  ASSERT_EQ(static_cast<int>(ros.size()), r.samples_size());
  EXPECT_EQ(ros[0].job_id, id);  // header.frame_id
  EXPECT_EQ(ros[0].names, (std::vector<std::string>{"joint1", "joint2", "joint3"}));
  EXPECT_EQ(joined_vec(ros[5].theta), joined(r.samples(5).theta()));  // position
  EXPECT_EQ(joined_vec(ros[5].tau), joined(r.samples(5).tau()));      // effort
  EXPECT_STREQ(dds::kRosStateTopic, "rt/impactsim/joint_states");
}

TEST(LiveStartup, ServerWithoutDdsAndServerWhoseDdsCannotStart) {
  const std::string dir = testing::make_temp_dir();
  {
    ServerProcess no_dds(kServer, dir, {"--no-dds"});
    EXPECT_TRUE(no_dds.started());
    EXPECT_NE(no_dds.log().find("live state off (--no-dds)"), std::string::npos) << no_dds.log();
  }
  // A configuration Cyclone rejects: the server says why and exits.
  setenv("CYCLONEDDS_URI", "<CycloneDDS><Domain><General><NoSuchElement/></General></Domain></CycloneDDS>", 1);
  ServerProcess broken(kServer, dir, {});
  unsetenv("CYCLONEDDS_URI");
  EXPECT_FALSE(broken.started());
  EXPECT_EQ(broken.stop(), 1);
  EXPECT_NE(broken.log().find("DDS cannot start"), std::string::npos) << broken.log();
  EXPECT_NE(broken.log().find("--no-dds"), std::string::npos);
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace impactsim
