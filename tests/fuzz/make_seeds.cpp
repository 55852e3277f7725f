// Writes the fuzz seed corpora: `fuzz_make_seeds tests/fuzz/corpus`.
// - scenario/: the example scenarios as they are, some as JSON (fully
//   specified, one line and indented) and some with "#set" override lines.
// - request/: one file per request message the server validates: the
//   selector byte request_fuzz.cpp expects, then the message's wire form.
// Deterministic: running it again rewrites the same files.
#include <google/protobuf/io/coded_stream.h>
#include <google/protobuf/io/zero_copy_stream_impl_lite.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "impactsim/core/simulate.hpp"
#include "impactsim/schema/convert.hpp"
#include "impactsim/schema/document.hpp"
#include "impactsim/v1/service.pb.h"

namespace {

namespace fs = std::filesystem;
using namespace impactsim;

const char* const kExamples[] = {"paper-proposed", "paper-baseline", "paper-min-norm",
                                 "five-link-gravity-rebound", "robust-floor", "robust-four-link"};

void write(const fs::path& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out << bytes;
  if (!out) {
    std::fprintf(stderr, "cannot write %s\n", path.c_str());
    std::exit(1);
  }
}

std::string read(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

v1::Scenario example(const std::string& name) {
  v1::Scenario s;
  const auto issues = schema::load_document(std::string(IMPACTSIM_EXAMPLES_DIR) + "/" + name + ".yaml", s);
  if (!issues.empty()) {
    std::fprintf(stderr, "%s: %s", name.c_str(), schema::format_issues(issues).c_str());
    std::exit(1);
  }
  return s;
}

// The selector byte, then the message (deterministic wire form).
void write_request(const fs::path& dir, const std::string& name, int selector,
                   const google::protobuf::Message& m) {
  std::string bytes(1, static_cast<char>(selector));
  {
    google::protobuf::io::StringOutputStream raw(&bytes);
    google::protobuf::io::CodedOutputStream out(&raw);
    out.SetSerializationDeterministic(true);
    m.SerializeToCodedStream(&out);
  }
  write(dir / (name + ".bin"), bytes);
}

void scenario_seeds(const fs::path& dir) {
  for (const char* name : kExamples)
    write(dir / (std::string(name) + ".yaml"), read(fs::path(IMPACTSIM_EXAMPLES_DIR) / (std::string(name) + ".yaml")));
  // JSON: fully specified (every default written out), indented and on one line.
  const core::Scenario paper = core::paper_scenario(core::Preset::proposed);
  write(dir / "paper-full.json", schema::to_json(schema::to_proto(paper)) + "\n");
  schema::JsonOptions one_line;
  one_line.indent = 0;
  write(dir / "paper-full-line.json", schema::to_json(schema::to_proto(paper), one_line) + "\n");
  write(dir / "five-link.json", schema::to_json(example("five-link-gravity-rebound"), one_line) + "\n");
  // Overrides on top of a file, as --set gives them.
  write(dir / "paper-set.yaml",
        "#set simulation.dt=0.002\n#set walls[0].restitution=0.5\n#set controller.kp=[100, 100]\n" +
            read(fs::path(IMPACTSIM_EXAMPLES_DIR) / "paper-proposed.yaml"));
  write(dir / "minimal-set.yaml",
        "#set initial.theta_deg[3]=10\n#set arm.links[3]={length: 0.5}\n#set simulation.on_impact=rebound\n"
        "trajectory: {quintic: {end_point: [1.5, 0.5], duration: 0.5}}\n"
        "walls: [{point: [2, 0], normal: [-1, 0]}]\n"
        "arm: {links: [{}, {}, {}], gravity: [0, -9.81]}\n"
        "initial: {theta_deg: [90, -90, 0]}\n");
  write(dir / "degrees-rates.json",
        R"({"initial": {"theta_deg": [170, -80, 5], "theta_dot_deg": [1, -2, 3]},)"
        R"( "trajectory": {"bang_bang": {"acceleration": [1, 0]}},)"
        R"( "controller": {"preset": "robust", "kappa_mode": "bounded", "kappa_fraction": 0.5},)"
        R"( "simulation": {"integrator": "semi_implicit_euler", "control_hold": "per_stage", "sample_every": 3}})"
        "\n");
}

void request_seeds(const fs::path& dir) {
  const v1::Scenario paper = example("paper-proposed");
  {
    v1::SubmitScenarioRequest r;
    *r.mutable_scenario() = paper;
    r.set_idempotency_key("seed-key-1");
    write_request(dir, "0-submit-paper", 0, r);
    *r.mutable_scenario() = example("five-link-gravity-rebound");
    r.clear_idempotency_key();
    write_request(dir, "0-submit-five-link", 0, r);
  }
  {
    v1::SubmitSweepRequest r;
    *r.mutable_scenario() = paper;
    v1::SweepAxis* kappa = r.add_axes();
    kappa->set_path("controller.kappa");
    kappa->add_values("1e3");
    kappa->add_values("1e4");
    v1::SweepAxis* dt = r.add_axes();
    dt->set_path("simulation.dt");
    dt->set_start(0.001);
    dt->set_stop(0.002);
    dt->set_count(2);
    r.set_idempotency_key("sweep-key");
    write_request(dir, "1-sweep-kappa-dt", 1, r);
    r.clear_axes();
    v1::SweepAxis* preset = r.add_axes();
    preset->set_path("controller.preset");
    preset->add_values("baseline");
    preset->add_values("proposed");
    preset->add_values("min_norm");
    r.clear_idempotency_key();
    write_request(dir, "1-sweep-preset", 1, r);
  }
  {
    v1::EvaluateStateRequest r;
    *r.mutable_scenario() = paper;
    v1::StateQuery* a = r.add_states();
    a->add_theta_deg(180);
    a->add_theta_deg(-90);
    a->add_theta_deg(0);
    v1::StateQuery* b = r.add_states();
    for (double v : {3.0, -1.5, 0.2}) b->add_theta(v);
    for (double v : {0.1, 0.0, -0.1}) b->add_theta_dot(v);
    for (double v : {0.5, 0.5}) b->add_x_desired(v);
    for (double v : {0.0, 0.1}) b->add_xdot_desired(v);
    for (double v : {1.0, 0.0}) b->add_xddot_desired(v);
    write_request(dir, "2-evaluate", 2, r);
  }
  {
    v1::GetResultRequest r;
    r.set_job_id("0123abcd-00000001");
    r.set_include_samples(true);
    r.set_sample_every(10);
    write_request(dir, "3-get-result", 3, r);
  }
  {
    v1::ListJobsRequest r;
    r.set_state(v1::JOB_STATE_QUEUED);
    r.set_page_size(10);
    r.set_page_token("5");
    write_request(dir, "4-list-jobs", 4, r);
  }
  v1::GetJobRequest job;
  job.set_job_id("0123abcd-00000001");
  v1::WatchJobRequest watch;
  watch.set_job_id(job.job_id());
  v1::CancelJobRequest cancel;
  cancel.set_job_id(job.job_id());
  write_request(dir, "5-watch-job", 5, watch);
  write_request(dir, "6-cancel-job", 6, cancel);
  write_request(dir, "7-get-job", 7, job);
  v1::GetSweepRequest sweep;
  sweep.set_sweep_id("0123abcd-s000001");
  write_request(dir, "8-get-sweep", 8, sweep);
  write_request(dir, "9-validate-paper", 9, paper);
  write_request(dir, "9-validate-robust-four-link", 9, example("robust-four-link"));
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: fuzz_make_seeds CORPUS_DIR (tests/fuzz/corpus)\n");
    return 2;
  }
  const fs::path root(argv[1]);
  fs::create_directories(root / "scenario");
  fs::create_directories(root / "request");
  scenario_seeds(root / "scenario");
  request_seeds(root / "request");
  return 0;
}
