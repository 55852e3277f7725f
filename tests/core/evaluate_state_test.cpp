#include "impactsim/core/evaluate_state.hpp"

#include <gtest/gtest.h>

#include <limits>

#include "impactsim/core/paper_scenario.hpp"
#include "impactsim/core/preset.hpp"
#include "impactsim/core/simulate.hpp"
#include "test_arms.hpp"

namespace impactsim::core {
namespace {

TEST(EvaluateState, IsTheControllerAtThatState) {
  const Scenario s = paper_scenario(Preset::proposed);
  StateQuery q;
  q.theta = testing::degrees({178, -89, -1});
  const auto ev = evaluate_state(s, q);
  ASSERT_TRUE(ev);
  // θ̇ = 0: every switching product is 0 and "≤ 0" adds the switched terms.
  EXPECT_TRUE(contains(ev->control.added, Term::torque));
  EXPECT_TRUE(contains(ev->control.added, Term::impact));
  EXPECT_FALSE(contains(ev->control.added, Term::damping));  // Kd = 0
  const JointVec tau = ev->mass * ev->control.thdd_command + ev->bias;
  EXPECT_LT((tau - ev->control.tau).norm(), 1e-9 * (1 + tau.norm()));
}

// eval and simulate build the controller in one place (scenario_controller):
// at the start state, eval's torque is the run's first, for every preset
// without the hold prediction (which computes it at a predicted state), the
// qp preset's floor pose and impact-ready constraints included (before, eval
// left the floor pose out, so qp's floor term was zero there).
TEST(EvaluateState, GivesTheRunsFirstTorqueForEveryPreset) {
  for (Preset p : kPresets) {
    SCOPED_TRACE(to_string(p));
    Scenario s = paper_scenario(p);
    if (p == Preset::qp)
      for (auto& l : s.arm.links) l.impulse_limit = 5.0;  // the impact-ready constraints on
    if (s.controller.hold_prediction) continue;
    const Result r = simulate(s);
    ASSERT_GT(r.samples.size(), 0u);
    StateQuery q;
    q.theta = s.theta0;
    q.target = s.trajectory.at(0.0, tip_position(s.arm, s.theta0));
    const auto ev = evaluate_state(s, q);
    ASSERT_TRUE(ev);
    EXPECT_EQ(ev->control.tau, r.samples.at(0).tau) << "eval and the run's first period";
  }
}

// Near the wall, where the qp preset's impact-ready constraints bind, eval
// at a recorded state gives the torque the run applied there; without the
// bounds it gives another.
TEST(EvaluateState, HasTheRunsImpactReadyConstraints) {
  Scenario s = paper_scenario(Preset::qp);
  const double limit[] = {6.15, 3.06, 9.07};
  for (std::size_t i = 0; i < 3; ++i) s.arm.links[i].impulse_limit = limit[i];
  const Result r = simulate(s);
  ASSERT_TRUE(r.summary.first_impact);
  ASSERT_GT(r.samples.size(), 3u);
  const Sample before = r.samples.at(r.samples.size() - 3);  // a control period's start, just before the impact
  ASSERT_LT(before.t, r.summary.first_impact->time);
  StateQuery q;
  q.theta = before.theta;
  q.theta_dot = before.theta_dot;
  q.target = s.trajectory.at(before.t, tip_position(s.arm, s.theta0));
  const auto ev = evaluate_state(s, q);
  ASSERT_TRUE(ev);
  EXPECT_LT((ev->control.tau - before.tau).norm(), 1e-9 * (1 + before.tau.norm()));
  Scenario unbounded = s;
  for (auto& l : unbounded.arm.links) l.impulse_limit = std::numeric_limits<double>::infinity();
  const auto free = evaluate_state(unbounded, q);
  ASSERT_TRUE(free);
  EXPECT_GT((free->control.tau - before.tau).norm(), 1e-3) << "the constraints bind at that state";
}

TEST(EvaluateState, RefusesAQueryOfTheWrongSize) {
  StateQuery q;
  q.theta = JointVec::Zero(2);
  EXPECT_FALSE(evaluate_state(paper_scenario(Preset::baseline), q));
}

}  // namespace
}  // namespace impactsim::core
