#include "impactsim/schema/convert.hpp"

#include "impactsim/core/simulate.hpp"

#include <cctype>
#include <cmath>
#include <gtest/gtest.h>

#include "impactsim/schema/document.hpp"

namespace impactsim::schema {
namespace {

std::vector<Issue> convert(const std::string& yaml, core::Scenario& out) {
  v1::Scenario proto;
  auto issues = parse_document(yaml, proto);
  if (!issues.empty()) return issues;
  return to_core(proto, out);
}

bool has(const std::vector<Issue>& issues, const std::string& path, const std::string& text) {
  for (const auto& i : issues)
    if (i.path == path && i.message.find(text) != std::string::npos) return true;
  return false;
}

void expect_same(const core::Scenario& a, const core::Scenario& b) {
  EXPECT_EQ(a.arm.dof(), b.arm.dof());
  for (int i = 0; i < a.arm.dof(); ++i) {
    EXPECT_DOUBLE_EQ(a.arm.links[i].length, b.arm.links[i].length);
    EXPECT_DOUBLE_EQ(a.arm.links[i].mass, b.arm.links[i].mass);
    EXPECT_DOUBLE_EQ(a.arm.links[i].com, b.arm.links[i].com);
    EXPECT_DOUBLE_EQ(a.arm.links[i].inertia, b.arm.links[i].inertia);
  }
  EXPECT_TRUE(a.theta0.isApprox(b.theta0, 1e-15));
  EXPECT_EQ(a.trajectory.kind, b.trajectory.kind);
  EXPECT_EQ(a.trajectory.acceleration, b.trajectory.acceleration);
  EXPECT_EQ(a.trajectory.duration, b.trajectory.duration);
  ASSERT_EQ(a.walls.size(), b.walls.size());
  for (std::size_t w = 0; w < a.walls.size(); ++w) {
    EXPECT_EQ(a.walls[w].point, b.walls[w].point);
    EXPECT_EQ(a.walls[w].normal, b.walls[w].normal);
    EXPECT_EQ(a.walls[w].restitution, b.walls[w].restitution);
  }
  EXPECT_EQ(a.controller.term_mode, b.controller.term_mode);
  EXPECT_EQ(a.controller.kappa, b.controller.kappa);
  EXPECT_EQ(a.controller.kappa_mode, b.controller.kappa_mode);
  EXPECT_EQ(a.controller.kappa_fraction, b.controller.kappa_fraction);
  EXPECT_EQ(a.controller.null_damping, b.controller.null_damping);
  EXPECT_EQ(a.controller.hold_prediction, b.controller.hold_prediction);
  EXPECT_EQ(a.controller.impact_braking, b.controller.impact_braking);
  EXPECT_EQ(a.controller.kp, b.controller.kp);
  EXPECT_EQ(a.controller.kv, b.controller.kv);
  EXPECT_EQ(a.controller.torque_limit, b.controller.torque_limit);
  EXPECT_EQ(a.simulation.dt, b.simulation.dt);
  EXPECT_EQ(a.simulation.duration, b.simulation.duration);
  EXPECT_EQ(a.simulation.integrator, b.simulation.integrator);
  EXPECT_EQ(a.simulation.control_hold, b.simulation.control_hold);
  EXPECT_EQ(a.simulation.on_impact, b.simulation.on_impact);
}

TEST(Convert, MinimalScenarioTakesThePaperDefaults) {
  core::Scenario s;
  const auto issues = convert(R"(
trajectory: {bang_bang: {acceleration: [3, -2]}}
walls: [{point: [1, 0], normal: [-1, 0]}]
)", s);
  ASSERT_TRUE(issues.empty()) << format_issues(issues);
  core::Scenario paper = core::paper_scenario(core::Preset::proposed);
  paper.name = s.name;
  expect_same(s, paper);
}

TEST(Convert, ProposedWithoutAWallSaysWhatToDo) {
  core::Scenario s;
  const auto issues = convert("trajectory: {bang_bang: {acceleration: [3, -2]}}", s);
  EXPECT_TRUE(has(issues, "controller.impact_wall", "needs a wall")) << format_issues(issues);
  EXPECT_TRUE(convert("trajectory: {bang_bang: {acceleration: [3, -2]}}\ncontroller: {preset: baseline}", s).empty());
}

TEST(Convert, PresetThenExplicitTerms) {
  core::Scenario s;
  ASSERT_TRUE(convert(R"(
trajectory: {bang_bang: {acceleration: [3, -2]}}
walls: [{point: [1, 0], normal: [-1, 0]}]
controller: {preset: baseline, impact_term: always, kappa_mode: bounded, inverse: inertia_squared}
simulation: {integrator: semi_implicit_euler, control_hold: per_stage, on_impact: rebound, duration: 3}
)", s).empty());
  EXPECT_EQ(s.controller.term_mode[core::Term::torque], core::TermMode::switched);
  EXPECT_EQ(s.controller.term_mode[core::Term::impact], core::TermMode::always);
  EXPECT_EQ(s.controller.kappa_mode, core::KappaMode::bounded);
  EXPECT_EQ(s.controller.inverse, core::GeneralizedInverse::inertia_squared);
  EXPECT_EQ(s.simulation.integrator, core::Integrator::semi_implicit_euler);
  EXPECT_EQ(s.simulation.control_hold, core::ControlHold::per_stage);
  EXPECT_EQ(s.simulation.on_impact, core::OnImpact::rebound);
  EXPECT_EQ(s.simulation.duration, 3.0);
}

TEST(Convert, FileLevelRulesAndPhysicalRulesAllReported) {
  core::Scenario s;
  const auto issues = convert(R"(
arm: {links: [{length: 1}, {length: -2}, {mass: 3}]}
initial: {theta: [0.1, 0.2, 0.3], theta_deg: [1, 2, 3]}
trajectory: {bang_bang: {acceleration: [3, -2, 1]}}
walls: [{point: [1], normal: [-1, 0], restitution: 2}]
controller: {kp: [1, 2, 3], preset: baseline}
simulation: {dt: -1}
)", s);
  EXPECT_TRUE(has(issues, "initial.theta_deg", "not both")) << format_issues(issues);
  EXPECT_TRUE(has(issues, "trajectory.bang_bang.acceleration", "must have 2 entries"));
  EXPECT_TRUE(has(issues, "walls[0].point", "must have 2 entries"));
  EXPECT_TRUE(has(issues, "controller.kp", "must have 2 entries"));
  EXPECT_TRUE(has(issues, "arm.links[1].length", "must be > 0, got -2"));
  EXPECT_TRUE(has(issues, "walls[0].restitution", "[0, 1]"));
  EXPECT_TRUE(has(issues, "simulation.dt", "must be > 0"));
}

TEST(Convert, RequiredFields) {
  core::Scenario s;
  auto issues = convert("arm: {links: [{}, {}, {}]}\ncontroller: {preset: baseline}", s);
  EXPECT_TRUE(has(issues, "trajectory", "is required")) << format_issues(issues);
  EXPECT_TRUE(has(issues, "initial.theta", "is required for a custom arm"));
  issues = convert("trajectory: {quintic: {end_point: [1, 1]}}\ncontroller: {preset: baseline}", s);
  EXPECT_TRUE(has(issues, "trajectory.quintic.duration", "is required"));
  issues = convert("trajectory: {bang_bang: {}}\nwalls: [{}]\ncontroller: {preset: baseline}", s);
  EXPECT_TRUE(has(issues, "trajectory.bang_bang.acceleration", "is required"));
  EXPECT_TRUE(has(issues, "walls[0].point", "is required"));
  EXPECT_TRUE(has(issues, "walls[0].normal", "is required"));
}

TEST(Convert, AbsurdSizesAreRejectedWithoutBuildingThem) {
  core::Scenario s;
  std::string links = "arm: {links: [";
  for (int i = 0; i < 1000; ++i) links += "{},";
  links += "{}]}\ntrajectory: {bang_bang: {acceleration: [1, 1]}}";
  EXPECT_TRUE(has(convert(links, s), "arm.links", "between 2 and 32"));
  std::string angles = "initial: {theta: [";
  for (int i = 0; i < 100; ++i) angles += "0,";
  angles += "0]}\ntrajectory: {bang_bang: {acceleration: [1, 1]}}\ncontroller: {preset: baseline}";
  EXPECT_TRUE(has(convert(angles, s), "initial.theta", "more than the 32 joints"));
}

TEST(Convert, UnknownEnumNumbersFromTheWire) {
  v1::Scenario proto;
  ASSERT_TRUE(parse_document("trajectory: {bang_bang: {acceleration: [1, 1]}}", proto).empty());
  proto.mutable_controller()->set_preset(static_cast<v1::Preset>(17));
  proto.mutable_simulation()->set_integrator(static_cast<v1::Integrator>(-3));
  core::Scenario s;
  const auto issues = to_core(proto, s);
  EXPECT_TRUE(has(issues, "controller.preset", "unknown value 17")) << format_issues(issues);
  EXPECT_TRUE(has(issues, "simulation.integrator", "unknown value -3"));
}

TEST(Convert, ImpactBrakingIsReadAndDefaultsToTen) {
  core::Scenario s;
  const char* base = "trajectory: {bang_bang: {acceleration: [3, -2]}}\nwalls: [{point: [1, 0], normal: [-1, 0]}]\n";
  ASSERT_TRUE(convert(base, s).empty());
  EXPECT_EQ(s.controller.impact_braking, 10.0);
  ASSERT_TRUE(convert(std::string(base) + "controller: {preset: qp, impact_braking: 2.5}", s).empty());
  EXPECT_EQ(s.controller.impact_braking, 2.5);
  const auto issues = convert(std::string(base) + "controller: {impact_braking: 0}", s);
  EXPECT_TRUE(has(issues, "controller.impact_braking", "must be > 0, got 0")) << format_issues(issues);
}

TEST(Convert, CoreToProtoToCoreIsTheIdentity) {
  for (core::Preset p : {core::Preset::min_norm, core::Preset::baseline, core::Preset::proposed}) {
    core::Scenario original = core::paper_scenario(p);
    original.arm.gravity = core::Vec2(0, -9.81);
    original.arm.links[1].com = 0.3;
    original.simulation.sample_every = 7;
    if (p == core::Preset::baseline) original.controller.impact_braking = 2.5;
    core::Scenario back;
    const auto issues = to_core(to_proto(original), back);
    ASSERT_TRUE(issues.empty()) << format_issues(issues);
    expect_same(original, back);
    EXPECT_EQ(back.arm.gravity, original.arm.gravity);
    EXPECT_EQ(back.simulation.sample_every, 7);
  }
}

// thin() is every k-th row and the last; thinned_slice() cuts the same rows
// in batches without building it (GetResult's readers of one shared result).
TEST(Convert, ThinnedSlicesAreTheThinnedRowsInBatches) {
  const core::Result r = core::simulate(core::paper_scenario(core::Preset::proposed));
  v1::SampleColumns cols;
  to_columns(r.samples, 1, cols);
  const int count = rows(cols);
  ASSERT_GT(count, 100);
  for (int every : {1, 2, 3, 7, 100, count - 1, count, count + 5}) {
    v1::SampleColumns thinned;
    thin(cols, every, thinned);
    // The rows expected: 0, k, 2k, … and the last.
    std::vector<int> expected;
    for (int i = 0; i < count; i += every) expected.push_back(i);
    if (expected.back() != count - 1) expected.push_back(count - 1);
    ASSERT_EQ(rows(thinned), static_cast<int>(expected.size())) << every;
    EXPECT_EQ(thinned_rows(cols, every), rows(thinned)) << every;
    for (std::size_t j = 0; j < expected.size(); ++j) {
      v1::SampleColumns want, got;
      slice(cols, expected[j], expected[j] + 1, want);
      slice(thinned, static_cast<int>(j), static_cast<int>(j) + 1, got);
      want.set_first_index(0);
      got.set_first_index(0);
      ASSERT_EQ(got.SerializeAsString(), want.SerializeAsString()) << every << " row " << j;
    }
    for (int batch : {1, 7, 64}) {
      for (int b = 0; b < rows(thinned); b += batch) {
        const int e = std::min(rows(thinned), b + batch);
        v1::SampleColumns want, got;
        slice(thinned, b, e, want);
        thinned_slice(cols, every, b, e, got);
        ASSERT_EQ(got.SerializeAsString(), want.SerializeAsString()) << every << " batch " << b;
      }
    }
  }
  v1::SampleColumns empty, out;
  EXPECT_EQ(thinned_rows(empty, 3), 0);
}

TEST(Convert, ResultCarriesSummaryImpactsAndThinnedSamples) {
  const core::Scenario s = core::paper_scenario(core::Preset::baseline);
  const core::Result r = core::simulate(s);
  v1::Result all, thin, none;
  to_proto(r, "x", all);
  to_proto(r, "x", thin, true, 100);
  to_proto(r, "x", none, false);
  EXPECT_EQ(static_cast<std::size_t>(all.samples_size()), r.samples.size());
  EXPECT_EQ(none.samples_size(), 0);
  // Every 100th sample plus the impact instant.
  EXPECT_EQ(thin.samples_size(), static_cast<int>((r.samples.size() - 1) / 100 + 1 +
                                                  ((r.samples.size() - 1) % 100 != 0)));
  EXPECT_EQ(thin.samples(thin.samples_size() - 1).t(), r.summary.first_impact->time);
  EXPECT_EQ(all.summary().end_reason(), v1::END_REASON_IMPACT);
  EXPECT_EQ(all.summary().first_impact().impulse(), r.summary.first_impact->impulse);
  EXPECT_EQ(all.summary().dof(), 3);
  EXPECT_EQ(all.impacts_size(), 1);
  EXPECT_EQ(all.summary().scenario_name(), "x");
  EXPECT_EQ(all.samples(0).terms_added(0), v1::TERM_TORQUE);
}

TEST(Convert, SampleColumnsHoldEveryKeptRowValueByValue) {
  // A rebound run of the paper scenario: several impacts, the terms switching.
  core::Scenario s = core::paper_scenario(core::Preset::proposed);
  s.simulation.on_impact = core::OnImpact::rebound;
  s.simulation.duration = 1.6;
  const core::Result r = core::simulate(s);
  ASSERT_GT(r.samples.size(), 1000u);
  for (int every : {1, 7, 100000}) {
    SCOPED_TRACE("every " + std::to_string(every));
    v1::SampleColumns c;
    to_columns(r.samples, every, c);
    std::vector<std::size_t> kept;
    for (std::size_t i = 0; i < r.samples.size(); i += static_cast<std::size_t>(every)) kept.push_back(i);
    if (kept.back() != r.samples.size() - 1) kept.push_back(r.samples.size() - 1);  // the last, always
    ASSERT_EQ(rows(c), static_cast<int>(kept.size()));
    ASSERT_EQ(c.dof(), 3);
    for (int k = 0; k < rows(c); ++k) {
      const core::Sample e = r.samples.at(kept[static_cast<std::size_t>(k)]);
      ASSERT_EQ(c.t(k), e.t) << k;
      for (int j = 0; j < 3; ++j) {
        ASSERT_EQ(c.theta(3 * k + j), e.theta[j]) << k;
        ASSERT_EQ(c.theta_dot(3 * k + j), e.theta_dot[j]) << k;
        ASSERT_EQ(c.theta_ddot(3 * k + j), e.theta_ddot[j]) << k;
        ASSERT_EQ(c.tau(3 * k + j), e.tau[j]) << k;
      }
      for (int d = 0; d < 2; ++d) {
        ASSERT_EQ(c.x(2 * k + d), e.x[d]) << k;
        ASSERT_EQ(c.xdot(2 * k + d), e.xdot[d]) << k;
        ASSERT_EQ(c.x_desired(2 * k + d), e.x_desired[d]) << k;
      }
      ASSERT_EQ(c.h(k), e.h) << k;
      ASSERT_EQ(c.kappa(k), e.kappa) << k;
      if (e.kappa_max) {
        ASSERT_EQ(c.kappa_max(k), *e.kappa_max) << k;
      } else {
        ASSERT_TRUE(std::isnan(c.kappa_max(k))) << k;
      }
      ASSERT_EQ(c.terms_added(k), e.terms) << k;
      ASSERT_EQ(c.tau_norm(k), e.tau_norm) << k;
    }
  }
  v1::SampleColumns empty;
  to_columns(core::SampleTable(), 1, empty);
  EXPECT_EQ(rows(empty), 0);
  EXPECT_EQ(empty.theta_size(), 0);
}

TEST(Convert, StateQueryDefaultsAndChecks) {
  const core::Scenario s = core::paper_scenario(core::Preset::proposed);
  v1::StateQuery q;
  q.add_theta(3.0);
  q.add_theta(-1.5);
  q.add_theta(0.1);
  core::StateQuery out;
  ASSERT_TRUE(to_core(q, s, out).empty());
  EXPECT_EQ(out.theta_dot, core::JointVec::Zero(3));
  EXPECT_EQ(out.target.x, core::tip_position(s.arm, out.theta));
  EXPECT_EQ(out.target.xddot, core::Vec2::Zero());
  q.add_theta_dot(1.0);
  q.add_x_desired(std::numeric_limits<double>::quiet_NaN());
  q.add_x_desired(0.0);
  auto issues = to_core(q, s, out, "line 3");
  EXPECT_TRUE(has(issues, "line 3.theta_dot", "must have 3 entries")) << format_issues(issues);
  q.clear_theta_dot();
  issues = to_core(q, s, out);
  EXPECT_TRUE(has(issues, "x_desired", "finite"));
}

TEST(Convert, EvaluationIsRowMajor) {
  const core::Scenario s = core::paper_scenario(core::Preset::proposed);
  core::StateQuery q;
  q.theta = core::paper_scenario(core::Preset::proposed).theta0;
  q.theta[2] = 0.2;
  q.theta_dot = core::JointVec::Zero(3);
  const core::StateEvaluation ev = *core::evaluate_state(s, q);
  v1::StateEvaluation out;
  to_proto(ev, out);
  ASSERT_EQ(out.mass_matrix_size(), 9);
  ASSERT_EQ(out.jacobian_size(), 6);
  EXPECT_EQ(out.mass_matrix(1), ev.mass(0, 1));
  EXPECT_EQ(out.jacobian(1), ev.jacobian(0, 1));
  EXPECT_EQ(out.jacobian(3), ev.jacobian(1, 0));
}

}  // namespace
}  // namespace impactsim::schema

namespace impactsim::schema {
namespace {

namespace pb = google::protobuf;

// Every double of a fully written scenario, by its field path.
void double_paths(const pb::Message& m, const std::string& prefix, std::vector<std::string>& out) {
  const pb::Descriptor* d = m.GetDescriptor();
  const pb::Reflection* r = m.GetReflection();
  for (int i = 0; i < d->field_count(); ++i) {
    const pb::FieldDescriptor* f = d->field(i);
    const std::string path = prefix.empty() ? f->name() : prefix + "." + f->name();
    if (f->is_repeated()) {
      for (int k = 0; k < r->FieldSize(m, f); ++k) {
        const std::string at = path + "[" + std::to_string(k) + "]";
        if (f->cpp_type() == pb::FieldDescriptor::CPPTYPE_DOUBLE) out.push_back(at);
        if (f->cpp_type() == pb::FieldDescriptor::CPPTYPE_MESSAGE)
          double_paths(r->GetRepeatedMessage(m, f, k), at, out);
      }
    } else if (f->cpp_type() == pb::FieldDescriptor::CPPTYPE_DOUBLE && r->HasField(m, f)) {
      out.push_back(path);
    } else if (f->cpp_type() == pb::FieldDescriptor::CPPTYPE_MESSAGE && r->HasField(m, f)) {
      double_paths(r->GetMessage(m, f), path, out);
    }
  }
}

TEST(Convert, EveryTermHasItsModeFieldAndItsProtoValue) {
  for (const core::TermInfo& t : core::kTerms) {
    const std::string field = std::string(t.name) + "_term";
    const auto* f = v1::Controller::descriptor()->FindFieldByName(field);
    ASSERT_NE(f, nullptr) << "scenario.proto's Controller has no " << field;
    EXPECT_EQ(f->enum_type(), v1::TermMode_descriptor());
    std::string upper;
    for (char c : t.name) upper += static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
    EXPECT_EQ(v1::Term_Name(to_proto(t.term)), "TERM_" + upper);
  }
  EXPECT_EQ(v1::Term_descriptor()->value_count(), core::kTermCount + 1);
  for (core::Preset p : core::kPresets)
    EXPECT_EQ(enum_short_name(*v1::Preset_descriptor()->FindValueByNumber(to_proto(p))), core::to_string(p));
  EXPECT_EQ(v1::Preset_descriptor()->value_count(), static_cast<int>(core::kPresets.size()) + 1);
  EXPECT_EQ(to_core(v1::PRESET_UNSPECIFIED), core::Preset::proposed);
}

TEST(Convert, APresetDecidesItsFieldsAndAnExplicitFieldOverridesIt) {
  core::Scenario s;
  ASSERT_TRUE(convert("trajectory: {bang_bang: {acceleration: [3, -2]}}\nwalls: [{point: [1, 0], normal: [-1, 0]}]\n"
                      "controller: {preset: robust, kappa_mode: fixed, damping_term: off}", s).empty());
  const core::ControllerConfig robust = core::preset_config(core::Preset::robust);
  EXPECT_EQ(s.controller.kappa_mode, core::KappaMode::fixed);               // explicit
  EXPECT_EQ(s.controller.term_mode[core::Term::damping], core::TermMode::off);  // explicit
  EXPECT_EQ(s.controller.kappa_fraction, robust.kappa_fraction);            // the preset's
  EXPECT_EQ(s.controller.null_damping, robust.null_damping);
  EXPECT_TRUE(s.controller.hold_prediction);
  EXPECT_EQ(s.controller.term_mode[core::Term::impact], core::TermMode::always);
  v1::Scenario p;
  ASSERT_TRUE(parse_document("controller: {preset: robust, kappa_mode: fixed, kappa_fraction: 0.3, kappa: 5}", p).empty());
  EXPECT_EQ(explicit_preset_fields(p.controller()), (std::vector<std::string>{"kappa_mode", "kappa_fraction"}));
}

TEST(Convert, ToProtoWritesOnlyThePresetFieldsThatDifferFromThePreset) {
  for (core::Preset preset : core::kPresets) {
    SCOPED_TRACE(std::string(core::to_string(preset)));
    core::Scenario s = core::paper_scenario(preset);
    v1::Scenario p = to_proto(s);
    EXPECT_EQ(p.controller().preset(), to_proto(preset));
    EXPECT_TRUE(explicit_preset_fields(p.controller()).empty());
    // Another preset put in its place is that preset, whole.
    for (core::Preset other : core::kPresets) {
      v1::Scenario q = p;
      q.mutable_controller()->set_preset(to_proto(other));
      core::Scenario back;
      ASSERT_TRUE(to_core(q, back).empty());
      const core::ControllerConfig want = core::preset_config(other);
      EXPECT_EQ(back.controller.term_mode, want.term_mode);
      EXPECT_EQ(back.controller.kappa_mode, want.kappa_mode);
      EXPECT_EQ(back.controller.null_damping, want.null_damping);
      EXPECT_EQ(back.controller.hold_prediction, want.hold_prediction);
    }
    // A config that differs from its preset keeps the difference, explicitly.
    s.controller.kappa_fraction = 0.25;
    s.controller.term_mode[core::Term::damping] = core::TermMode::switched;
    p = to_proto(s);
    EXPECT_EQ(explicit_preset_fields(p.controller()), (std::vector<std::string>{"damping_term", "kappa_fraction"}));
    core::Scenario back;
    ASSERT_TRUE(to_core(p, back).empty());
    expect_same(s, back);
  }
}

// Written against a named preset: that preset, and explicitly each of its
// fields the config differs from it in; the same config back.
TEST(Convert, ToProtoAgainstANamedPresetKeepsItsName) {
  core::Scenario s = core::paper_scenario(core::Preset::baseline);
  s.controller.term_mode[core::Term::impact] = core::TermMode::switched;
  for (core::Preset named : core::kPresets) {
    SCOPED_TRACE(std::string(core::to_string(named)));
    const v1::Scenario p = to_proto(s, named);
    EXPECT_EQ(p.controller().preset(), to_proto(named));
    core::Scenario back;
    ASSERT_TRUE(to_core(p, back).empty());
    expect_same(s, back);
  }
  EXPECT_EQ(explicit_preset_fields(to_proto(s, core::Preset::baseline).controller()),
            (std::vector<std::string>{"impact_term"}));
}

// A run's warning reaches the API under its own name: every core code
// maps to the proto code of the same name (convert.cpp maps them by
// number), and nothing is left over on either side.
TEST(Convert, EveryWarningCodeIsTheProtoCodeOfTheSameName) {
  const google::protobuf::EnumDescriptor* codes = v1::WarningCode_descriptor();
  int count = 0;
  for (int c = 0; c <= static_cast<int>(core::WarningCode::qp_not_converged); ++c, ++count) {
    core::Result r;
    core::Warning w;
    w.code = static_cast<core::WarningCode>(c);
    r.summary.warnings.push_back(w);
    v1::Result out;
    to_proto(r, "s", out);
    ASSERT_EQ(out.summary().warnings_size(), 1);
    std::string name(core::to_string(w.code));
    for (char& ch : name) ch = static_cast<char>(std::toupper(static_cast<unsigned char>(ch)));
    const google::protobuf::EnumValueDescriptor* v = codes->FindValueByNumber(out.summary().warnings(0).code());
    ASSERT_NE(v, nullptr) << name;
    EXPECT_EQ(v->name(), "WARNING_CODE_" + name);
  }
  EXPECT_EQ(codes->value_count(), count + 1) << "a proto code without a core one (UNSPECIFIED aside)";
  // And the periods it counts.
  core::Result r;
  r.summary.qp_not_converged_periods = 5;
  r.summary.task_over_limit_periods = 7;
  v1::Result out;
  to_proto(r, "s", out);
  EXPECT_EQ(out.summary().qp_not_converged_periods(), 5);
  EXPECT_EQ(out.summary().task_over_limit_periods(), 7);
}

TEST(Convert, RadiansThatLookLikeDegreesAreAWarningNamingThetaDeg) {
  core::Scenario s;
  ASSERT_TRUE(convert("initial: {theta: [3.1, 180, -90]}\ntrajectory: {bang_bang: {acceleration: [3, -2]}}\n"
                      "walls: [{point: [5, 0], normal: [-1, 0]}]", s).empty());
  ASSERT_EQ(s.input_warnings.size(), 2u);
  EXPECT_EQ(s.input_warnings[0].code, core::WarningCode::angle_in_degrees);
  EXPECT_EQ(s.input_warnings[0].joint, 1);
  EXPECT_NE(s.input_warnings[0].message.find("initial.theta_deg"), std::string::npos);
  // And the run reports it.
  EXPECT_EQ(core::simulate(s).summary.warnings.front().code, core::WarningCode::angle_in_degrees);
  core::Scenario d;
  ASSERT_TRUE(convert("initial: {theta_deg: [3.1, 180, -90]}\ntrajectory: {bang_bang: {acceleration: [3, -2]}}\n"
                      "controller: {preset: baseline}", d).empty());
  EXPECT_TRUE(d.input_warnings.empty());
}

TEST(Convert, AngleLimitsAndHealthThresholds) {
  core::Scenario s;
  ASSERT_TRUE(convert("arm: {links: [{}, {angle_limit_deg: [-120, 10]}, {}]}\ninitial: {theta_deg: [180, -90, 0]}\n"
                      "trajectory: {bang_bang: {acceleration: [3, -2]}}\nhealth: {tracking_error: 0.01, null_speed: 5}\n"
                      "controller: {preset: baseline}",
                      s).empty());
  EXPECT_NEAR(s.arm.links[1].angle_min, -120.0 * 3.14159265358979323846 / 180.0, 1e-15);
  EXPECT_TRUE(std::isinf(s.arm.links[0].angle_max));
  EXPECT_EQ(s.health.tracking_error, 0.01);
  EXPECT_EQ(s.health.null_speed, 5.0);
  EXPECT_FALSE(s.health.impact_offset);
  core::Scenario back;
  ASSERT_TRUE(to_core(to_proto(s), back).empty());
  EXPECT_EQ(back.arm.links[1].angle_max, s.arm.links[1].angle_max);
  EXPECT_EQ(back.health.null_speed, 5.0);
  auto issues = convert("arm: {links: [{angle_limit_deg: [10]}, {angle_limit_deg: [5, -5]}, {}]}\n"
                        "initial: {theta_deg: [180, -90, 0]}\ntrajectory: {bang_bang: {acceleration: [3, -2]}}\n"
                        "health: {tracking_error: -1}", s);
  EXPECT_TRUE(has(issues, "arm.links[0].angle_limit_deg", "2 entries")) << format_issues(issues);
  EXPECT_TRUE(has(issues, "arm.links[1].angle_limit_deg", "min < max")) << format_issues(issues);
  EXPECT_TRUE(has(issues, "health.tracking_error", "> 0")) << format_issues(issues);
}

TEST(Convert, ImpactBoundsAreOptionalFiniteAndPositive) {
  core::Scenario s;
  ASSERT_TRUE(convert("arm: {links: [{impact_speed_limit: 3}, {impulse_limit: 40}, {}]}\n"
                      "initial: {theta_deg: [180, -90, 0]}\ntrajectory: {bang_bang: {acceleration: [3, -2]}}\n"
                      "controller: {preset: baseline}",
                      s).empty());
  EXPECT_EQ(s.arm.links[0].impact_speed_limit, 3.0);
  EXPECT_TRUE(std::isinf(s.arm.links[0].impulse_limit));
  EXPECT_EQ(s.arm.links[1].impulse_limit, 40.0);
  EXPECT_TRUE(std::isinf(s.arm.links[2].impact_speed_limit));
  core::Scenario back;
  ASSERT_TRUE(to_core(to_proto(s), back).empty());
  EXPECT_EQ(back.arm.links[0].impact_speed_limit, 3.0);
  EXPECT_EQ(back.arm.links[1].impulse_limit, 40.0);
  EXPECT_FALSE(to_proto(s).arm().links(2).has_impulse_limit());
  auto issues = convert("arm: {links: [{impact_speed_limit: 0}, {impulse_limit: .inf}, {impulse_limit: .nan}]}\n"
                        "initial: {theta_deg: [180, -90, 0]}\ntrajectory: {bang_bang: {acceleration: [3, -2]}}\n", s);
  EXPECT_TRUE(has(issues, "arm.links[0].impact_speed_limit", "> 0")) << format_issues(issues);
  EXPECT_TRUE(has(issues, "arm.links[1].impulse_limit", "finite")) << format_issues(issues);
  EXPECT_TRUE(has(issues, "arm.links[2].impulse_limit", "finite")) << format_issues(issues);
}

TEST(Convert, SummaryCarriesTheJumpMetricsAndTheImpulseFloor) {
  core::Scenario s = core::paper_scenario(core::Preset::baseline);
  s.simulation.on_impact = core::OnImpact::rebound;
  s.simulation.duration = 3.0;
  const core::Result r = core::simulate(s);
  ASSERT_TRUE(r.summary.impulse_floor);
  v1::Summary p;
  to_proto(r.summary, 3, p);
  ASSERT_EQ(p.peak_abs_joint_impulse_size(), 3);
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(p.peak_abs_delta_theta_dot(i), r.summary.peak_abs_delta_theta_dot[i]);
    EXPECT_EQ(p.peak_abs_theta_dot_after(i), r.summary.peak_abs_theta_dot_after[i]);
    EXPECT_EQ(p.peak_abs_joint_impulse(i), r.summary.peak_abs_joint_impulse[i]);
    EXPECT_EQ(p.first_impact().theta_dot_after(i), r.summary.first_impact->theta_dot_after[i]);
    EXPECT_EQ(p.first_impact().joint_impulse(i), r.summary.first_impact->joint_impulse[i]);
    EXPECT_EQ(p.impulse_floor().theta(i), r.summary.impulse_floor->maximum.theta[i]);
  }
  EXPECT_EQ(p.impulse_floor().impulse(), r.summary.impulse_floor->impulse);
  EXPECT_EQ(p.impulse_floor().h_max(), r.summary.impulse_floor->maximum.h);
  EXPECT_TRUE(p.impulse_floor().certified());
  EXPECT_EQ(p.impulse_floor().contact(0), r.summary.impulse_floor->contact.x());
  core::Scenario free = s;
  free.walls.clear();
  v1::Summary q;
  to_proto(core::simulate(free).summary, 3, q);
  EXPECT_FALSE(q.has_impulse_floor());
  EXPECT_EQ(q.peak_abs_joint_impulse_size(), 0);
}

// Issue 7: NaN or an infinity in any numeric field of a scenario is rejected,
// and the rejection names that field (or the vector it belongs to).
TEST(Convert, NonFiniteInEveryNumericFieldIsRejectedByItsPath) {
  for (core::Preset preset : {core::Preset::proposed, core::Preset::robust}) {
    v1::Scenario base = to_proto(core::paper_scenario(preset));
    // The preset's fields too, written out.
    write_preset_fields(core::preset_config(preset), nullptr, *base.mutable_controller());
    std::vector<std::string> paths;
    double_paths(base, "", paths);
    ASSERT_GT(paths.size(), 20u);
    for (const std::string& path : paths) {
      for (const char* value : {".nan", ".inf", "-.inf"}) {
        v1::Scenario s = base;
        ASSERT_TRUE(set_path(s, path, value).empty()) << path;
        core::Scenario out;
        const auto issues = to_core(s, out);
        bool named = false;
        for (const Issue& i : issues)
          named = named || (!i.path.empty() && (path.rfind(i.path, 0) == 0 || i.path.rfind(path, 0) == 0));
        EXPECT_TRUE(named) << path << " = " << value << " gave: " << format_issues(issues);
      }
    }
  }
}

}  // namespace
}  // namespace impactsim::schema
