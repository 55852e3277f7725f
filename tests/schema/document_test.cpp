#include "impactsim/schema/document.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <limits>

#include "impactsim/v1/result.pb.h"
#include "impactsim/v1/scenario.pb.h"

namespace impactsim::schema {
namespace {

// The scenario file from the issue, verbatim.
constexpr const char* kPaperProposed = R"(
name: paper-proposed
arm:            # omitted → the paper's arm: 3 thin rods, 1 m, 10 kg, no gravity
  links:
    - {length: 1.0, mass: 10.0}
    - {length: 1.0, mass: 10.0}
    - {length: 1.0, mass: 10.0}
initial: {theta_deg: [180, -90, 0]}
trajectory:
  bang_bang: {acceleration: [3, -2], duration: 2.0}
walls:
  - {point: [1, 0], normal: [-1, 0], restitution: 0.9}
controller:
  preset: proposed          # min_norm | baseline | proposed; or set the terms:
  # torque_term: switched   # off | switched | always
  # impact_term: switched
  kappa: 1.0e4
  kappa_mode: fixed         # fixed | bounded
  kp: [256, 256]
  kv: [32, 32]
  torque_limit: [1000, 1000, 1000]
simulation: {dt: 0.001, integrator: rk4, control_hold: zoh, duration: 2.0, on_impact: stop}
)";

std::string dump(const std::vector<Issue>& issues) { return format_issues(issues); }

bool has(const std::vector<Issue>& issues, const std::string& path, const std::string& text) {
  for (const auto& i : issues)
    if (i.path == path && i.message.find(text) != std::string::npos) return true;
  return false;
}

TEST(Document, ParsesTheIssueScenarioVerbatim) {
  v1::Scenario s;
  const auto issues = parse_document(kPaperProposed, s);
  ASSERT_TRUE(issues.empty()) << dump(issues);
  EXPECT_EQ(s.name(), "paper-proposed");
  ASSERT_EQ(s.arm().links_size(), 3);
  EXPECT_EQ(s.arm().links(2).mass(), 10.0);
  EXPECT_FALSE(s.arm().links(0).has_com());
  EXPECT_EQ(s.initial().theta_deg(1), -90.0);
  EXPECT_EQ(s.trajectory().bang_bang().acceleration(1), -2.0);
  EXPECT_EQ(s.walls(0).normal(0), -1.0);
  EXPECT_EQ(s.controller().preset(), v1::PRESET_PROPOSED);
  EXPECT_EQ(s.controller().kappa(), 1e4);
  EXPECT_EQ(s.controller().kappa_mode(), v1::KAPPA_MODE_FIXED);
  EXPECT_EQ(s.simulation().integrator(), v1::INTEGRATOR_RK4);
  EXPECT_EQ(s.simulation().control_hold(), v1::CONTROL_HOLD_ZOH);
  EXPECT_EQ(s.simulation().on_impact(), v1::ON_IMPACT_STOP);
}

TEST(Document, JsonIsAcceptedAndRoundTrips) {
  v1::Scenario a;
  ASSERT_TRUE(parse_document(kPaperProposed, a).empty());
  const std::string json = to_json(a);
  v1::Scenario b;
  const auto issues = parse_document(json, b);
  ASSERT_TRUE(issues.empty()) << dump(issues) << json;
  EXPECT_EQ(a.SerializeAsString(), b.SerializeAsString());
  // One-line form too.
  const std::string compact = to_json(a, {0, true});
  EXPECT_EQ(compact.find('\n'), std::string::npos);
  v1::Scenario c;
  ASSERT_TRUE(parse_document(compact, c).empty());
  EXPECT_EQ(a.SerializeAsString(), c.SerializeAsString());
}

TEST(Document, DoublesRoundTripExactly) {
  v1::Sample s;
  for (double v : {0.1, 1.0 / 3.0, 1e-300, 6.02214076e23, -2.5e-7, 135.35146420675028})
    s.add_theta(v);
  v1::Sample back;
  ASSERT_TRUE(parse_document(to_json(s), back).empty());
  ASSERT_EQ(back.theta_size(), s.theta_size());
  for (int i = 0; i < s.theta_size(); ++i) EXPECT_EQ(back.theta(i), s.theta(i));
}

TEST(Document, UnknownFieldsAreErrorsNamingThePathAndTheKnownFields) {
  v1::Scenario s;
  const auto issues = parse_document("controller: {kapa: 3}\nwals: []\n", s);
  EXPECT_TRUE(has(issues, "controller.kapa", "unknown field")) << dump(issues);
  EXPECT_TRUE(has(issues, "controller.kapa", "kappa"));
  EXPECT_TRUE(has(issues, "wals", "unknown field"));
  EXPECT_EQ(issues.size(), 2u);
}

// Review: a key given twice was read twice, the second replacing the first
// (a second `simulation:` block halved the run without a word) or, for a
// list, adding to it.
TEST(Document, AKeyGivenTwiceInAMappingIsAnError) {
  v1::Scenario s;
  auto issues = parse_document("simulation: {dt: 0.001}\nwalls: []\nsimulation: {dt: 0.002}\n", s);
  EXPECT_TRUE(has(issues, "simulation", "is given twice")) << dump(issues);
  EXPECT_EQ(issues.size(), 1u) << dump(issues);
  issues = parse_document("{\"simulation\": {\"dt\": 0.001, \"dt\": 0.002}}", s);
  EXPECT_TRUE(has(issues, "simulation.dt", "is given twice")) << dump(issues);
  // The same key in two mappings is two fields.
  EXPECT_TRUE(parse_document("simulation: {dt: 0.001}\ncontroller: {kappa: 1}\n", s).empty());
}

TEST(Document, TypeErrorsNameTheFieldAndTheValue) {
  v1::Scenario s;
  const auto issues = parse_document(R"(
arm: {links: [{length: abc}, {mass: [1, 2]}]}
simulation: {sample_every: 2.5, max_impacts: 99999999999}
controller: {saturate: maybe, kp: 3}
walls: {point: [1, 0]}
)",
                                     s);
  EXPECT_TRUE(has(issues, "arm.links[0].length", "must be a number, got 'abc'")) << dump(issues);
  EXPECT_TRUE(has(issues, "arm.links[1].mass", "must be a number, got a list"));
  EXPECT_TRUE(has(issues, "simulation.sample_every", "whole number"));
  EXPECT_TRUE(has(issues, "simulation.max_impacts", "32-bit"));
  EXPECT_TRUE(has(issues, "controller.saturate", "true or false"));
  EXPECT_TRUE(has(issues, "controller.kp", "must be a list"));
  EXPECT_TRUE(has(issues, "walls", "must be a list"));
}

TEST(Document, EnumsByShortOrFullNameAndUnknownNamesListTheChoices) {
  v1::Scenario s;
  ASSERT_TRUE(parse_document("controller: {preset: MIN_NORM, torque_term: TERM_MODE_ALWAYS}", s).empty());
  EXPECT_EQ(s.controller().preset(), v1::PRESET_MIN_NORM);
  EXPECT_EQ(s.controller().torque_term(), v1::TERM_MODE_ALWAYS);
  v1::Scenario t;
  const auto issues = parse_document("controller: {preset: fast, inverse: pinv}", t);
  EXPECT_TRUE(has(issues, "controller.preset", "must be one of min_norm, baseline, proposed, robust, qp, got 'fast'"))
      << dump(issues);
  EXPECT_TRUE(has(issues, "controller.inverse", "pseudoinverse, inertia_squared"));
}

TEST(Document, OneofAllowsOneKind) {
  v1::Scenario s;
  const auto issues = parse_document(
      "trajectory: {bang_bang: {acceleration: [1, 1]}, quintic: {end_point: [1, 1], duration: 1}}", s);
  EXPECT_TRUE(has(issues, "trajectory.quintic", "only one of bang_bang, quintic")) << dump(issues);
}

TEST(Document, NonFiniteNumbersParseSoThatValidationCanNameThem) {
  v1::Scenario s;
  ASSERT_TRUE(parse_document("initial: {theta: [.nan, .inf, -.inf, NaN]}", s).empty());
  EXPECT_TRUE(std::isnan(s.initial().theta(0)));
  EXPECT_TRUE(std::isinf(s.initial().theta(1)));
  EXPECT_LT(s.initial().theta(2), 0);
  EXPECT_TRUE(std::isnan(s.initial().theta(3)));
  // And they are written as null, which reads back as a type error, not a number.
  EXPECT_NE(to_json(s).find("null"), std::string::npos);
}

TEST(Document, SyntaxErrorsAndNonMappingsAndHugeDocuments) {
  v1::Scenario s;
  auto issues = parse_document("arm: {links: [", s);
  ASSERT_EQ(issues.size(), 1u);
  EXPECT_NE(issues[0].message.find("not valid YAML/JSON"), std::string::npos);
  issues = parse_document("[1, 2, 3]", s);
  EXPECT_TRUE(has(issues, "", "must be a mapping"));
  issues = parse_document(std::string(kMaxDocumentBytes + 1, ' '), s);
  EXPECT_TRUE(has(issues, "", "more than the limit"));
  issues = load_document("/nonexistent/file.yaml", s);
  EXPECT_TRUE(has(issues, "", "cannot read /nonexistent/file.yaml"));
}

// Found by tests/fuzz/scenario_fuzz: yaml-cpp passes bytes through, so a
// Latin-1 name reached the proto string field, which the server then could
// not parse (proto3 strings are UTF-8) and to_json wrote out as invalid JSON.
TEST(Document, StringsMustBeUtf8) {
  v1::Scenario s;
  auto issues = parse_document("name: caf\xe9 noir\n", s);
  ASSERT_EQ(issues.size(), 1u) << dump(issues);
  EXPECT_TRUE(has(issues, "name", "must be UTF-8 text, but byte 3 (0xe9)")) << dump(issues);
  for (const char* bad : {"\xc0\xaf", "\xed\xa0\x80", "\xf4\x90\x80\x80", "\xe2\x82", "\x80"}) {
    v1::Scenario t;
    EXPECT_TRUE(has(parse_document(std::string("name: a") + bad + "\n", t), "name", "UTF-8")) << bad;
  }
  ASSERT_TRUE(parse_document("name: caf\xc3\xa9 \xe2\x82\xac \xf0\x9f\xa4\x96\n", s).empty());
  EXPECT_EQ(s.name(), "caf\xc3\xa9 \xe2\x82\xac \xf0\x9f\xa4\x96");
  EXPECT_TRUE(has(set_path(s, "name", "x\xff"), "name", "UTF-8"));
}

// Found by tests/fuzz/scenario_fuzz: YAML aliases repeat their anchor's
// content, so a 35 kB file of 5000 aliases to a wall whose point is a list
// of 5000 numbers expanded to 25 million (26 s, 600 MB); a sweep axis value
// (set_path) did the same on the server.
TEST(Document, AliasesMayNotExpandPastTheDocumentsSize) {
  v1::Scenario s;
  ASSERT_TRUE(parse_document("controller: {kp: &k [1, 2], kv: *k}\n", s).empty());
  EXPECT_EQ(s.controller().kv_size(), 2);

  std::string ones, aliases;
  for (int i = 0; i < 5000; ++i) ones += i ? ", 1" : "1";
  for (int i = 1; i < 5000; ++i) aliases += ", *w";
  const std::string walls = "[&w {point: &p [" + ones + "]}" + aliases + "]";
  // Refused where the budget ran out, once.
  auto refused = [](const std::vector<Issue>& issues) {
    return std::count_if(issues.begin(), issues.end(), [](const Issue& i) {
      return i.path.rfind("walls[", 0) == 0 &&
             i.message.find("expands to more values than it has bytes") != std::string::npos;
    });
  };
  auto issues = parse_document("walls: " + walls + "\n", s);
  EXPECT_EQ(refused(issues), 1) << dump(issues);
  v1::Scenario t;
  issues = set_path(t, "walls", walls);
  EXPECT_EQ(refused(issues), 1) << dump(issues);
}

TEST(Document, NullLeavesTheDefaultAndUnsetOptionalsAreNullInJson) {
  v1::Scenario s;
  ASSERT_TRUE(parse_document("controller: {kappa: ~}", s).empty());
  EXPECT_FALSE(s.controller().has_kappa());
  const std::string json = to_json(s.controller());
  EXPECT_NE(json.find("\"kappa\": null"), std::string::npos) << json;
  EXPECT_EQ(to_json(s.controller(), {2, false}).find("\"kappa\""), std::string::npos);
}

TEST(Document, EnumShortNames) {
  EXPECT_EQ(enum_short_name(*v1::GeneralizedInverse_descriptor()->FindValueByNumber(2)),
            "inertia_squared");
  EXPECT_EQ(enum_short_name(*v1::EndReason_descriptor()->FindValueByNumber(3)),
            "sustained_contact");
  EXPECT_EQ(enum_short_name(*v1::Integrator_descriptor()->FindValueByNumber(2)),
            "semi_implicit_euler");
}

}  // namespace
}  // namespace impactsim::schema

namespace impactsim::schema {
namespace {

TEST(SetPath, SetsScalarsListsElementsEnumsAndMessages) {
  v1::Scenario s;
  ASSERT_TRUE(parse_document(kPaperProposed, s).empty());
  auto ok = [&](const char* a) {
    const auto issues = apply_assignment(s, a);
    EXPECT_TRUE(issues.empty()) << a << ": " << format_issues(issues);
  };
  ok("simulation.dt=0.0005");
  EXPECT_EQ(s.simulation().dt(), 0.0005);
  ok("initial.theta_deg[2]=0.01");
  EXPECT_EQ(s.initial().theta_deg(2), 0.01);
  EXPECT_EQ(s.initial().theta_deg(0), 180.0);
  ok("controller.preset=baseline");
  EXPECT_EQ(s.controller().preset(), v1::PRESET_BASELINE);
  ok("controller.kp=[100, 50]");
  EXPECT_EQ(s.controller().kp(1), 50.0);
  ok("walls[0].normal=[0, 1]");
  EXPECT_EQ(s.walls(0).normal(1), 1.0);
  ok("walls[1]={point: [0, -1], normal: [0, 1]}");
  EXPECT_EQ(s.walls_size(), 2);
  ok("arm.links[0].length=0.5");
  EXPECT_EQ(s.arm().links(0).length(), 0.5);
  EXPECT_EQ(s.arm().links(0).mass(), 10.0);
  ok("trajectory.quintic={end_point: [1, 1], duration: 1}");
  EXPECT_TRUE(s.trajectory().has_quintic());
  EXPECT_FALSE(s.trajectory().has_bang_bang());
  ok("controller.kappa=~");
  EXPECT_FALSE(s.controller().has_kappa());
}

// A number skips the YAML parser (document.cpp): it must set
// what YAML's reading of it sets, and fail as that fails, for every kind of
// field. The text with a trailing space (YAML trims it; no plain decimal)
// takes the parser, and is the reference.
TEST(SetPath, APlainNumberSetsWhatYamlWouldAndFailsAsItWould) {
  v1::Scenario base;
  ASSERT_TRUE(parse_document(kPaperProposed, base).empty());
  for (const char* path : {"simulation.dt", "simulation.sample_every", "simulation.max_impacts",
                           "initial.theta_deg[1]", "initial.theta_deg[3]", "name", "controller.preset",
                           "controller.kp", "walls[0]"}) {
    for (const char* text : {"0.0005", "-3", "+2", ".5", "5.", "1e3", "1E-3", "-0", "007", "1e400", "2.5e+2",
                             "-1.5e-7", "12345678901234567890", "inf", "-inf", "NaN", "nan(1)", "1.0.0", "1e", "-", "+", ".",
                             "e5", "0x10", "1_0", "+-1"}) {
      v1::Scenario fast = base, parsed = base;
      const std::vector<Issue> a = set_path(fast, path, text);
      const std::vector<Issue> b = set_path(parsed, path, std::string(text) + " ");
      EXPECT_EQ(format_issues(a), format_issues(b)) << path << "=" << text;
      EXPECT_EQ(fast.SerializeAsString(), parsed.SerializeAsString()) << path << "=" << text;
    }
  }
}

TEST(SetPath, ErrorsNameThePathAndTheRule) {
  v1::Scenario s;
  ASSERT_TRUE(parse_document(kPaperProposed, s).empty());
  auto first = [&](const char* a) {
    const auto issues = apply_assignment(s, a);
    return issues.empty() ? std::string("(no error)") : issues[0].path + ": " + issues[0].message;
  };
  EXPECT_NE(first("simulation.dtt=1").find("simulation.dtt: unknown field"), std::string::npos);
  EXPECT_NE(first("initial.theta_deg[7]=1").find("out of range (3 entries"), std::string::npos);
  EXPECT_NE(first("simulation.dt[0]=1").find("takes no index"), std::string::npos);
  EXPECT_NE(first("walls.point=1").find("give an index"), std::string::npos);
  EXPECT_NE(first("simulation.dt.x=1").find("has no fields"), std::string::npos);
  EXPECT_NE(first("simulation.dt=fast").find("must be a number, got 'fast'"), std::string::npos);
  EXPECT_NE(first("controller.preset=fast").find("must be one of"), std::string::npos);
  EXPECT_NE(first("nonsense").find("is not PATH=VALUE"), std::string::npos);
  EXPECT_NE(first("initial.theta_deg[x]=1").find("malformed index"), std::string::npos);
  // A failed element assignment leaves the list as it was.
  EXPECT_EQ(s.initial().theta_deg_size(), 3);
  EXPECT_EQ(s.initial().theta_deg(1), -90.0);
  (void)first("initial.theta_deg[1]=abc");
  EXPECT_EQ(s.initial().theta_deg_size(), 3);
}

}  // namespace
}  // namespace impactsim::schema

namespace impactsim::schema {
namespace {

TEST(Json, StringsEscapeQuotesBackslashesAndControls) {
  EXPECT_EQ(json_string("a\"b\\c\nd\te\x01"), "\"a\\\"b\\\\c\\nd\\te\\u0001\"");
  EXPECT_EQ(json_string("τ [N·m]"), "\"τ [N·m]\"") << "UTF-8 passes through";
}

TEST(Json, NumbersAreShortestRoundTripAndNonFiniteIsNull) {
  EXPECT_EQ(json_number(0.1), "0.1");
  EXPECT_EQ(json_number(1.0 / 3.0), "0.3333333333333333");
  EXPECT_EQ(std::strtod(json_number(1.0 / 3.0).c_str(), nullptr), 1.0 / 3.0);
  EXPECT_EQ(json_number(std::numeric_limits<double>::quiet_NaN()), "null");
  EXPECT_EQ(json_number(-std::numeric_limits<double>::infinity()), "null");
}

}  // namespace
}  // namespace impactsim::schema
