#include "impactsim/schema/random_trials.hpp"

#include <gtest/gtest.h>

#include <cmath>

#include "impactsim/core/simulator.hpp"
#include "impactsim/schema/document.hpp"
#include "impactsim/schema/numbers.hpp"

namespace impactsim::schema {
namespace {

constexpr double kPi = 3.14159265358979323846;

v1::Scenario paper() { return to_proto(core::paper_scenario(core::Preset::proposed)); }

std::vector<Perturbation> parse_all(std::initializer_list<const char*> specs) {
  std::vector<Perturbation> out;
  for (const char* s : specs) {
    Perturbation p;
    std::string error;
    EXPECT_TRUE(parse_perturbation(s, p, error)) << s << ": " << error;
    out.push_back(p);
  }
  return out;
}

core::Scenario trial(const TrialPlan& plan, std::size_t t) {
  v1::Scenario s = plan.canonical;
  for (const std::string& a : plan.points[t].assignments) EXPECT_TRUE(apply_assignment(s, a).empty()) << a;
  core::Scenario c;
  const auto issues = to_core(s, c);
  EXPECT_TRUE(issues.empty()) << format_issues(issues);
  return c;
}

TEST(RandomTrials, PerturbationsParse) {
  Perturbation p;
  std::string error;
  ASSERT_TRUE(parse_perturbation("walls[0].restitution=±0.05", p, error)) << error;
  EXPECT_EQ(p.path, "walls[0].restitution");
  EXPECT_EQ(p.amount, 0.05);
  EXPECT_FALSE(p.relative);
  ASSERT_TRUE(parse_perturbation("arm.links[*].mass=+-2%", p, error)) << error;
  EXPECT_EQ(p.amount, 2.0);
  EXPECT_TRUE(p.relative);
  for (const auto& [bad, why] : {std::pair{"walls[0].restitution", "PATH=±AMOUNT"},
                                 std::pair{"x=0.05", "must start with ±"},
                                 std::pair{"x=±-1", ">= 0"},
                                 std::pair{"x=±nan", "finite"},
                                 std::pair{"x=±100%", "below 100"}}) {
    EXPECT_FALSE(parse_perturbation(bad, p, error)) << bad;
    EXPECT_NE(error.find(why), std::string::npos) << bad << ": " << error;
  }
}

TEST(RandomTrials, EachTrialStaysWithinItsBoundsAndIsValid) {
  const v1::Scenario base = paper();
  TrialPlan plan;
  const auto ps = parse_all({"initial.theta_deg=±0.01", "walls[0].point[0]=±0.005", "walls[0].restitution=±0.05",
                             "arm.links[*].mass=±2%"});
  ASSERT_TRUE(random_trials(base, ps, 200, 7, plan).empty());
  EXPECT_EQ(plan.label_names,
            (std::vector<std::string>{"trial", "initial.theta_deg", "walls[0].point[0]", "walls[0].restitution",
                                      "arm.links[0].mass", "arm.links[1].mass", "arm.links[2].mass"}));
  ASSERT_EQ(plan.points.size(), 200u);
  core::Scenario nominal;
  ASSERT_TRUE(to_core(base, nominal).empty());
  double lo = 1, hi = -1, sum = 0;
  for (std::size_t t = 0; t < plan.points.size(); ++t) {
    EXPECT_EQ(plan.points[t].labels[0], std::to_string(t));
    const core::Scenario c = trial(plan, t);
    for (int i = 0; i < 3; ++i) {
      EXPECT_LE(std::abs(c.theta0[i] - nominal.theta0[i]), 0.01 * kPi / 180 * (1 + 1e-9));
      EXPECT_LE(std::abs(c.arm.links[i].mass / nominal.arm.links[i].mass - 1), 0.02 + 1e-12);
      EXPECT_EQ(c.arm.links[i].length, nominal.arm.links[i].length);
    }
    EXPECT_LE(std::abs(c.walls[0].point.x() - nominal.walls[0].point.x()), 0.005);
    EXPECT_EQ(c.walls[0].point.y(), nominal.walls[0].point.y());
    const double r = (c.walls[0].restitution - nominal.walls[0].restitution) / 0.05;
    lo = std::min(lo, r), hi = std::max(hi, r), sum += r;
  }
  // Uniform on [−1, 1): 200 draws come near both ends, and average near 0.
  EXPECT_LT(lo, -0.9);
  EXPECT_GT(hi, 0.9);
  EXPECT_LT(std::abs(sum / 200), 0.15);
}

TEST(RandomTrials, TheSameSeedGivesTheSameTrialsAndAPrefixIsAShorterRun) {
  const auto ps = parse_all({"walls[0].restitution=±0.05", "controller.kappa=±10%"});
  TrialPlan a, b, c, d;
  ASSERT_TRUE(random_trials(paper(), ps, 50, 42, a).empty());
  ASSERT_TRUE(random_trials(paper(), ps, 50, 42, b).empty());
  ASSERT_TRUE(random_trials(paper(), ps, 10, 42, c).empty());
  ASSERT_TRUE(random_trials(paper(), ps, 50, 43, d).empty());
  for (std::size_t t = 0; t < 50; ++t) {
    EXPECT_EQ(a.points[t].assignments, b.points[t].assignments);
    EXPECT_NE(a.points[t].assignments, d.points[t].assignments);
    if (t < 10) {
      EXPECT_EQ(a.points[t].assignments, c.points[t].assignments);
    }
  }
  EXPECT_NE(a.points[0].assignments, a.points[1].assignments);
  // The values round-trip: what a label says is what the trial runs.
  double v = 0;
  ASSERT_TRUE(parse_number(a.points[3].labels[1], v));
  EXPECT_EQ(trial(a, 3).walls[0].restitution, v);
}

TEST(RandomTrials, OneEntryOfAnAngleListKeptInRadians) {
  TrialPlan plan;
  ASSERT_TRUE(random_trials(paper(), parse_all({"initial.theta_deg[2]=±0.5"}), 20, 1, plan).empty());
  EXPECT_EQ(plan.label_names, (std::vector<std::string>{"trial", "initial.theta_deg[2]"}));
  core::Scenario nominal;
  ASSERT_TRUE(to_core(paper(), nominal).empty());
  for (std::size_t t = 0; t < 20; ++t) {
    const core::Scenario c = trial(plan, t);
    EXPECT_NEAR(c.theta0[0], nominal.theta0[0], 1e-14);
    EXPECT_NEAR(c.theta0[1], nominal.theta0[1], 1e-14);
    EXPECT_LE(std::abs(c.theta0[2] - nominal.theta0[2]), 0.5 * kPi / 180 + 1e-14);
    double label = 0;
    ASSERT_TRUE(parse_number(plan.points[t].labels[1], label));
    EXPECT_NEAR(c.theta0[2], label * kPi / 180, 1e-15);
  }
}

// A file as people write it: links by length and mass (com and inertia
// derived), no simulation.duration (the trajectory's), stream options.
constexpr const char* kDerivedDefaults = R"(
name: derived-defaults
arm:
  links:
    - {length: 1.0, mass: 10.0}
    - {length: 1.0, mass: 10.0}
    - {length: 1.0, mass: 10.0}
initial: {theta_deg: [180, -90, 0]}
trajectory:
  bang_bang: {acceleration: [3, -2], duration: 2.0}
walls:
  - {point: [WALL_X, 0], normal: [-1, 0], restitution: 0.9}
controller: {preset: proposed, kappa: 1.0e4}
simulation: {dt: 0.001}
stream: {enabled: false, publish_every: 3, realtime_factor: 0.5}
)";

v1::Scenario derived_defaults(const char* wall_x) {
  std::string text = kDerivedDefaults;
  text.replace(text.find("WALL_X"), 6, wall_x);
  v1::Scenario s;
  const auto issues = parse_document(text, s);
  EXPECT_TRUE(issues.empty()) << format_issues(issues);
  return s;
}

// The file with --set LABEL=VALUE of each value trial t drew, as simulate
// --set runs it.
core::Scenario with_set(const v1::Scenario& file, const TrialPlan& plan, std::size_t t) {
  v1::Scenario s = file;
  for (std::size_t k = 1; k < plan.label_names.size(); ++k) {
    const std::string set = plan.label_names[k] + "=" + plan.points[t].labels[k];
    EXPECT_TRUE(apply_assignment(s, set).empty()) << set;
  }
  core::Scenario c;
  const auto issues = to_core(s, c);
  EXPECT_TRUE(issues.empty()) << format_issues(issues);
  return c;
}

std::string summary_of(const core::Scenario& c) {
  v1::Summary out;
  to_proto(core::simulate(c).summary, c.arm.dof(), out);
  return out.SerializeAsString();
}

v1::Scenario trial_document(const TrialPlan& plan, std::size_t t) {
  v1::Scenario s = plan.canonical;
  for (const std::string& a : plan.points[t].assignments) EXPECT_TRUE(apply_assignment(s, a).empty()) << a;
  return s;
}

TEST(RandomTrials, ATrialIsTheFileWithSetOfTheValuesDrawnSoADerivedInertiaFollowsItsMass) {
  const v1::Scenario file = derived_defaults("1");
  TrialPlan plan;
  ASSERT_TRUE(random_trials(file, parse_all({"arm.links[*].mass=±2%", "walls[0].restitution=±0.05"}), 4, 3, plan)
                  .empty());
  for (std::size_t t = 0; t < plan.points.size(); ++t) {
    const core::Scenario c = trial(plan, t);
    for (const core::Link& l : c.arm.links) EXPECT_DOUBLE_EQ(l.inertia, l.mass * l.length * l.length / 12.0);
    EXPECT_NE(c.arm.links[0].mass, 10.0);
    const std::string ran = summary_of(c);
    EXPECT_EQ(ran, summary_of(with_set(file, plan, t))) << "trial " << t;
    // The stream options stay: a trial job on a server streams as the file says.
    EXPECT_EQ(trial_document(plan, t).stream().SerializeAsString(), file.stream().SerializeAsString());
  }
}

TEST(RandomTrials, APerturbedTrajectoryDurationMovesTheDefaultSimulationDuration) {
  const v1::Scenario file = derived_defaults("10");  // out of reach: each run lasts its duration
  TrialPlan plan;
  ASSERT_TRUE(random_trials(file, parse_all({"trajectory.bang_bang.duration=±0.2"}), 4, 3, plan).empty());
  for (std::size_t t = 0; t < plan.points.size(); ++t) {
    const core::Scenario c = trial(plan, t);
    EXPECT_NE(c.trajectory.duration, 2.0);
    EXPECT_EQ(c.simulation.duration, c.trajectory.duration) << "trial " << t;
    EXPECT_EQ(summary_of(c), summary_of(with_set(file, plan, t))) << "trial " << t;
    EXPECT_EQ(trial_document(plan, t).stream().SerializeAsString(), file.stream().SerializeAsString());
  }
}

TEST(RandomTrials, OneLinkOfThePapersArmOfAFileThatLeavesTheArmOut) {
  v1::Scenario file = derived_defaults("1");
  file.clear_arm();
  file.clear_initial();
  TrialPlan plan;
  ASSERT_TRUE(random_trials(file, parse_all({"arm.links[1].mass=±2%"}), 3, 1, plan).empty());
  core::Scenario nominal;
  ASSERT_TRUE(to_core(file, nominal).empty());
  for (std::size_t t = 0; t < plan.points.size(); ++t) {
    const core::Scenario c = trial(plan, t);
    ASSERT_EQ(c.arm.dof(), 3);
    EXPECT_EQ(c.theta0, nominal.theta0);
    EXPECT_EQ(c.arm.links[0].mass, nominal.arm.links[0].mass);
    EXPECT_LE(std::abs(c.arm.links[1].mass / nominal.arm.links[1].mass - 1), 0.02);
    EXPECT_DOUBLE_EQ(c.arm.links[1].inertia, c.arm.links[1].mass / 12.0);
  }
}

TEST(RandomTrials, AnEntryOfAListTheFileGivesInTheOtherUnit) {
  const v1::Scenario file = derived_defaults("1");  // initial.theta_deg
  TrialPlan plan;
  ASSERT_TRUE(random_trials(file, parse_all({"initial.theta[1]=±0.001"}), 3, 1, plan).empty());
  EXPECT_EQ(plan.label_names, (std::vector<std::string>{"trial", "initial.theta[1]"}));
  core::Scenario nominal;
  ASSERT_TRUE(to_core(file, nominal).empty());
  for (std::size_t t = 0; t < plan.points.size(); ++t) {
    const core::Scenario c = trial(plan, t);
    EXPECT_NEAR(c.theta0[0], nominal.theta0[0], 1e-14);
    EXPECT_LE(std::abs(c.theta0[1] - nominal.theta0[1]), 0.001);
    double label = 0;
    ASSERT_TRUE(parse_number(plan.points[t].labels[1], label));
    EXPECT_EQ(c.theta0[1], label);
  }
}

TEST(RandomTrials, BadPerturbationsAreNamedWithTheirRule) {
  TrialPlan plan;
  auto first = [&](std::initializer_list<const char*> specs, long long n = 5) {
    const auto issues = random_trials(paper(), parse_all(specs), n, 1, plan);
    return issues.empty() ? std::string() : issues[0].path + ": " + issues[0].message;
  };
  EXPECT_NE(first({"walls[0].restitutio=±0.1"}).find("perturb[0]: walls[0].restitutio: unknown field"),
            std::string::npos);
  EXPECT_NE(first({"walls[3].restitution=±0.1"}).find("out of range (1 entries)"), std::string::npos);
  EXPECT_NE(first({"walls[0]=±0.1"}).find("is a message"), std::string::npos);
  EXPECT_NE(first({"arm.links.mass=±0.1"}).find("give an index"), std::string::npos);
  EXPECT_NE(first({"simulation.sample_every=±1"}).find("only numbers (double fields)"), std::string::npos);
  EXPECT_NE(first({"controller.preset=±1"}).find("only numbers"), std::string::npos);
  EXPECT_NE(first({"walls[0].restitution=±0.1"}, 0).find("1..100000"), std::string::npos);
  EXPECT_NE(first({"walls[0].restitution=±0.1"}, kMaxTrials + 1).find("1..100000"), std::string::npos);
  EXPECT_NE(first({}).find("at least one"), std::string::npos);
  // One field, one perturbation (a degree list kept in radians is written whole).
  EXPECT_NE(first({"initial.theta_deg[0]=±1", "initial.theta_deg[1]=±1"})
                .find("perturb[1]: initial.theta_deg is also perturbed by perturb[0]"),
            std::string::npos)
      << first({"initial.theta_deg[0]=±1", "initial.theta_deg[1]=±1"});
  EXPECT_NE(first({"initial.theta[0]=±0.1", "initial.theta_deg[1]=±1"}).find("also perturbed"), std::string::npos);
  EXPECT_NE(first({"walls[0].point=±0.1", "walls[0].point[0]=±0.1"}).find("also perturbed"), std::string::npos);
  EXPECT_NE(first({"walls[0].restitution=±0.1", "walls[0].restitution=±0.2"}).find("also perturbed"),
            std::string::npos);
  EXPECT_EQ(first({"walls[0].point[0]=±0.1", "walls[0].point[1]=±0.1"}), "");  // two entries of a plain list: fine
  v1::Scenario no_walls = paper();
  no_walls.clear_walls();
  no_walls.mutable_controller()->set_impact_term(v1::TERM_MODE_OFF);
  EXPECT_FALSE(random_trials(no_walls, parse_all({"walls[*].restitution=±0.1"}), 5, 1, plan).empty())
      << "[*] over an empty list matches nothing";
  v1::Scenario broken = paper();
  broken.mutable_simulation()->set_dt(-1);
  EXPECT_FALSE(random_trials(broken, parse_all({"walls[0].restitution=±0.1"}), 5, 1, plan).empty());
}

}  // namespace
}  // namespace impactsim::schema
