#include "impactsim/core/term_kernels.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "impactsim/core/paper_scenario.hpp"
#include "impactsim/core/simulate.hpp"
#include "term_inputs_fixture.hpp"
#include "test_arms.hpp"

namespace impactsim::core {
namespace {

using testing::random_arm;
using testing::random_vec;

constexpr double kPi = 3.14159265358979323846;

TEST(FloorTerm, KernelIsTheProjectedSpringTowardTheFloorPose) {
  std::mt19937 rng(44);
  const JointVec q = random_vec(4, rng, 2.0);
  testing::KernelSetup k(random_arm(4, rng, true), q, random_vec(4, rng, 1.0));
  JointVec acc;
  k.config.floor_gain = 9.0;
  EXPECT_FALSE(floor_term(k.inputs(), k.out, acc)) << "no floor pose: never added";
  EXPECT_EQ(acc.norm(), 0.0);
  JointVec target = random_vec(4, rng, 2.0);
  k.floor_pose = target;
  k.config.floor_gain = 0.0;
  EXPECT_FALSE(floor_term(k.inputs(), k.out, acc)) << "kf = 0: never added";
  k.config.floor_gain = 9.0;
  ASSERT_TRUE(floor_term(k.inputs(), k.out, acc));
  JointVec difference = target - q;
  for (int i = 0; i < 4; ++i) difference[i] = std::remainder(difference[i], 2 * kPi);
  EXPECT_LT((acc - 9.0 * k.projector * difference).norm(), 1e-12);
  EXPECT_LT((k.data.jacobian * acc).norm(), 1e-10) << "in the null space";
  // A turn away is the same pose: the spring takes the short way.
  k.floor_pose = target + JointVec::Constant(4, 2 * kPi);
  JointVec same;
  ASSERT_TRUE(floor_term(k.inputs(), k.out, same));
  EXPECT_LT((same - acc).norm(), 1e-9);
  // At the floor pose: no pull.
  testing::KernelSetup at(k.arm, target, random_vec(4, rng, 1.0));
  at.floor_pose = target;
  at.config.floor_gain = 9.0;
  ASSERT_TRUE(floor_term(at.inputs(), at.out, acc));
  EXPECT_LT(acc.norm(), 1e-12);
}

// Review: for a joint with limits the spring pulled toward the floor
// angle's lowest representative within them, a turn away when the limits
// are wider than a turn. It takes the representative nearest the joint,
// the short way when that stays within the limits, the long way when not.
TEST(FloorTerm, AJointWithLimitsTakesTheNearestWayWithinThem) {
  std::mt19937 rng(45);
  const JointVec q = random_vec(3, rng, 1.0);
  ArmModel arm = random_arm(3, rng, true);
  testing::KernelSetup free(arm, q, random_vec(3, rng, 1.0));
  free.config.floor_gain = 4.0;
  JointVec target = q + JointVec::Constant(3, 0.3);
  free.floor_pose = target;
  JointVec short_way;
  ASSERT_TRUE(floor_term(free.inputs(), free.out, short_way));
  for (Link& l : arm.links) {
    l.angle_min = -400 * kPi / 180;
    l.angle_max = 400 * kPi / 180;
  }
  testing::KernelSetup wide(arm, q, JointVec::Zero(3));
  wide.config.floor_gain = 4.0;
  for (int turns : {-1, 0, 1}) {  // any representative within the limits: the same pull
    wide.floor_pose = target + JointVec::Constant(3, 2 * kPi * turns);
    JointVec acc;
    ASSERT_TRUE(floor_term(wide.inputs(), wide.out, acc));
    EXPECT_LT((acc - short_way).norm(), 1e-9 * (1 + short_way.norm())) << turns << " turns";
  }
  // Limits [0, 2.5π] and θ2 = 0.2 with its floor at −0.2 (given as 2π − 0.2,
  // its only representative within them): the short way would leave them.
  for (Link& l : arm.links) {
    l.angle_min = 0.0;
    l.angle_max = 2.5 * kPi;
  }
  JointVec q2(3);
  q2 << 1.0, 0.2, 1.0;
  testing::KernelSetup tight(arm, q2, JointVec::Zero(3));
  tight.config.floor_gain = 1.0;
  JointVec floor(3);
  floor << 1.0, 2 * kPi - 0.2, 1.0;
  tight.floor_pose = floor;
  JointVec acc;
  ASSERT_TRUE(floor_term(tight.inputs(), tight.out, acc));
  JointVec long_way(3);
  long_way << 0.0, 2 * kPi - 0.4, 0.0;
  EXPECT_LT((acc - tight.projector * long_way).norm(), 1e-9);
}

// The qp preset on the paper scenario with limits that are never reached
// is the run without them (an impulse of 27.5 N·s instead of 15.4 before).
TEST(FloorTerm, LimitsThatAreNeverReachedChangeNothing) {
  Scenario s = paper_scenario(Preset::qp);
  const Result plain = simulate(s);
  for (Link& l : s.arm.links) {
    l.angle_min = -400 * kPi / 180;
    l.angle_max = 400 * kPi / 180;
  }
  const Result limited = simulate(s);
  ASSERT_TRUE(plain.summary.first_impact && limited.summary.first_impact);
  EXPECT_NEAR(limited.summary.first_impact->impulse, plain.summary.first_impact->impulse,
              1e-9 * plain.summary.first_impact->impulse);
  EXPECT_TRUE(limited.summary.warnings.empty());
}

TEST(FloorTerm, GoesThroughTheTermMechanismTowardTheFloor) {
  // The floor term alone, always on and damped, on the paper scenario: it is
  // reported as added and the arm meets the wall with a larger H than the
  // min-norm run (the torque limits are the QP's business, not the term's).
  Scenario s = paper_scenario(Preset::min_norm);
  const Result plain = simulate(s);
  s.controller.term_mode[Term::floor] = TermMode::always;
  s.controller.term_mode[Term::damping] = TermMode::always;
  s.controller.floor_gain = 25.0;
  s.controller.null_damping = 10.0;
  const Result pulled = simulate(s);
  ASSERT_TRUE(plain.summary.first_impact && pulled.summary.first_impact);
  EXPECT_GT(pulled.summary.branches.with(Term::floor), 0);
  EXPECT_GT(pulled.summary.first_impact->h, 2 * plain.summary.first_impact->h);
  EXPECT_LT(pulled.summary.first_impact->impulse, plain.summary.first_impact->impulse);
  // Off: the min-norm run, bit for bit.
  s.controller.term_mode[Term::floor] = TermMode::off;
  s.controller.term_mode[Term::damping] = TermMode::off;
  EXPECT_EQ(simulate(s).summary.first_impact->impulse, plain.summary.first_impact->impulse);
}

}  // namespace
}  // namespace impactsim::core
