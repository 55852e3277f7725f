// Fuzz target: a scenario file as `impactctl simulate FILE --set ...` reads it.
//
// The input is the file's text (YAML or JSON). Leading lines "#set PATH=VALUE"
// are YAML comments, so the document parses the same with or without them,
// and each is also applied as a --set override, as schema::load_scenario does.
// A scenario that converts cleanly is then run through core::Simulator for a
// few control periods only (duration, periods and impacts capped), so that
// each input takes well under 10 ms.
//
// Invariants beyond "no crash, no hang, no huge allocation":
// - every issue explains itself (a non-empty message);
// - an accepted file survives the wire: its message parses back (what the
//   server does with impactctl's SubmitScenario);
// - a valid scenario written out fully specified (to_proto, to_json) reads
//   back to the same scenario (the server hashes exactly that).
#include <google/protobuf/io/coded_stream.h>
#include <google/protobuf/io/zero_copy_stream_impl_lite.h>

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "fuzz_check.hpp"
#include "impactsim/core/simulate.hpp"
#include "impactsim/schema/convert.hpp"
#include "impactsim/schema/document.hpp"
#include "impactsim/v1/result.pb.h"
#include "impactsim/v1/scenario.pb.h"

namespace {

using namespace impactsim;

constexpr std::string_view kSet = "#set ";
constexpr std::size_t kMaxOverrides = 8;
constexpr std::int64_t kMaxPeriods = 64;       // control periods per input
constexpr std::int64_t kMaxPeriodsLarge = 16;  // for arms of more than 8 joints
constexpr int kMaxImpacts = 16;

std::string deterministic_bytes(const google::protobuf::Message& m) {
  std::string bytes;
  google::protobuf::io::StringOutputStream raw(&bytes);
  google::protobuf::io::CodedOutputStream out(&raw);
  out.SetSerializationDeterministic(true);
  m.SerializeToCodedStream(&out);
  out.Trim();
  return bytes;
}

// The overrides at the head of the text: "#set PATH=VALUE" lines.
std::vector<std::string> leading_overrides(std::string_view text) {
  std::vector<std::string> overrides;
  std::size_t pos = 0;
  while (overrides.size() < kMaxOverrides && text.compare(pos, kSet.size(), kSet) == 0) {
    const std::size_t eol = text.find('\n', pos);
    const std::size_t end = eol == std::string_view::npos ? text.size() : eol;
    overrides.emplace_back(text.substr(pos + kSet.size(), end - pos - kSet.size()));
    if (eol == std::string_view::npos) break;
    pos = eol + 1;
  }
  return overrides;
}

// Written out fully specified and read back: the same scenario.
void check_round_trip(const core::Scenario& scenario) {
  const v1::Scenario written = schema::to_proto(scenario);
  const std::string json = schema::to_json(written);
  v1::Scenario reread;
  auto issues = schema::parse_document(json, reread);
  fuzz::expect(issues.empty(), "to_json output does not parse back:\n" + schema::format_issues(issues) +
                                   json);
  core::Scenario again;
  issues = schema::to_core(reread, again);
  fuzz::expect(issues.empty(), "a valid scenario, written out, is invalid:\n" +
                                   schema::format_issues(issues) + json);
  fuzz::expect(deterministic_bytes(schema::to_proto(again)) == deterministic_bytes(written),
               "a valid scenario, written out and read back, changed:\n" + json + "\nbecame\n" +
                   schema::to_json(schema::to_proto(again)));
}

void simulate_briefly(core::Scenario scenario) {
  core::SimulationConfig& sim = scenario.simulation;
  const std::int64_t cap = scenario.arm.dof() > 8 ? kMaxPeriodsLarge : kMaxPeriods;
  sim.duration = std::min(sim.duration, static_cast<double>(cap) * sim.dt);
  sim.max_impacts = std::min(sim.max_impacts, kMaxImpacts);
  core::Simulator simulator(scenario);
  std::int64_t periods = 0;
  while (periods++ <= cap + 1 && simulator.step()) {
  }
  fuzz::expect(simulator.finished(), "the simulation did not end within its capped duration");
  const core::Result result = simulator.take_result();
  v1::Result out;
  schema::to_proto(result, scenario.name, out, /*include_samples=*/true, 3);
  schema::to_columns(result.samples, 2, *out.mutable_columns());
  (void)schema::to_json(out);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  v1::Scenario proto;
  // schema::load_scenario without the file: parse, then the overrides in order.
  std::vector<schema::Issue> issues = schema::parse_document(text, proto);
  for (const std::string& o : leading_overrides(text))
    for (schema::Issue& i : schema::apply_assignment(proto, o)) issues.push_back(std::move(i));
  fuzz::expect_explained(issues, "parse_document/apply_assignment");
  (void)schema::format_issues(issues);
  if (!issues.empty()) return 0;
  // What impactctl would send: the server must be able to parse it.
  v1::Scenario received;
  fuzz::expect(received.ParseFromString(proto.SerializeAsString()),
               "an accepted scenario file does not survive the wire (invalid UTF-8 in a string?)");

  core::Scenario scenario;
  issues = schema::to_core(proto, scenario);
  fuzz::expect_explained(issues, "to_core");
  if (!issues.empty()) return 0;
  fuzz::expect(core::validate(scenario).empty(), "to_core accepted what core::validate rejects");

  check_round_trip(scenario);
  simulate_briefly(scenario);
  return 0;
}
