#include "impactsim/core/simulator.hpp"

#include "impactsim/core/paper_scenario.hpp"
#include "impactsim/core/evaluate_state.hpp"
#include "impactsim/core/validation.hpp"

#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <algorithm>
#include <random>
#include <tuple>

#include "test_arms.hpp"

// Counts heap allocations while `g_count_mallocs` is set (glibc interposition).
#if defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer) || \
    __has_feature(memory_sanitizer)
#define IMPACTSIM_SANITIZED 1
#endif
#endif
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
#define IMPACTSIM_SANITIZED 1
#endif
#ifndef IMPACTSIM_SANITIZED
#define IMPACTSIM_COUNT_MALLOC 1
extern "C" void* __libc_malloc(std::size_t);
extern "C" void* __libc_calloc(std::size_t, std::size_t);
extern "C" void* __libc_realloc(void*, std::size_t);
extern "C" void* __libc_memalign(std::size_t, std::size_t);
static std::atomic<bool> g_count_mallocs{false};
static std::atomic<long> g_mallocs{0};
static void count() {
  if (g_count_mallocs.load(std::memory_order_relaxed)) ++g_mallocs;
}
extern "C" void* malloc(std::size_t size) {
  count();
  return __libc_malloc(size);
}
extern "C" void* calloc(std::size_t n, std::size_t size) {
  count();
  return __libc_calloc(n, size);
}
extern "C" void* realloc(void* p, std::size_t size) {
  count();
  return __libc_realloc(p, size);
}
extern "C" void* aligned_alloc(std::size_t alignment, std::size_t size) {
  count();
  return __libc_memalign(alignment, size);
}
#endif

namespace impactsim::core {
namespace {

using testing::degrees;

// A user's arm (issue 16, part 0): 4 unequal links with gravity, a wall
// tilted 15°, rebound, tight unequal limits.
Scenario users_arm(Preset preset) {
  Scenario user = paper_scenario(preset);
  user.arm.links = {Link::rod(0.9, 9), Link::rod(0.7, 6), Link::rod(0.5, 3), Link::rod(0.4, 2)};
  user.arm.gravity = Vec2(0, -9.81);
  user.theta0 = testing::degrees({100, -60, -40, -30});
  user.controller.torque_limit = JointVec(4);
  user.controller.torque_limit << 300, 200, 100, 50;
  user.walls[0].point = Vec2(1.5, 0);
  user.walls[0].normal = Vec2(-0.9659258262890683, 0.25881904510252074);
  user.walls[0].restitution = 0.8;
  user.trajectory.acceleration = Vec2(1.0, -0.5);
  user.simulation.on_impact = OnImpact::rebound;
  user.simulation.duration = 2.5;
  return user;
}

// |a − b| ≤ 1e-12 · max(1, |b|).
bool same_to_1e12(double a, double b) { return std::abs(a - b) <= 1e-12 * std::max(1.0, std::abs(b)); }

::testing::AssertionResult same_vec(const char* what, const JointVec& a, const JointVec& b) {
  if (a.size() != b.size()) return ::testing::AssertionFailure() << what << ": sizes differ";
  for (int i = 0; i < a.size(); ++i)
    if (!same_to_1e12(a[i], b[i]))
      return ::testing::AssertionFailure() << what << "[" << i << "] " << a[i] << " against " << b[i];
  return ::testing::AssertionSuccess();
}

// ---------------------------------------------------------------- the paper

// ---------------------------------------------------------------- behaviour

TEST(Simulate, DeterministicBitForBit) {
  for (Preset p : {Preset::baseline, Preset::proposed}) {
    const Result a = simulate(paper_scenario(p));
    const Result b = simulate(paper_scenario(p));
    ASSERT_EQ(a.samples.size(), b.samples.size());
    for (std::size_t i = 0; i < a.samples.size(); ++i) {
      const Sample sa = a.samples.at(i), sb = b.samples.at(i);
      ASSERT_EQ(std::memcmp(sa.theta.data(), sb.theta.data(), sizeof(double) * 3), 0) << i;
      ASSERT_EQ(std::memcmp(sa.tau.data(), sb.tau.data(), sizeof(double) * 3), 0) << i;
    }
    EXPECT_EQ(std::memcmp(&a.summary.first_impact->impulse, &b.summary.first_impact->impulse,
                          sizeof(double)), 0);
  }
}

TEST(Simulate, ImpactIsLocatedInsideTheStep) {
  for (Integrator integ : {Integrator::rk4, Integrator::semi_implicit_euler}) {
    for (ControlHold hold : {ControlHold::zoh, ControlHold::per_stage}) {
      Scenario s = paper_scenario(Preset::baseline);
      s.simulation.integrator = integ;
      s.simulation.control_hold = hold;
      const Result r = simulate(s);
      ASSERT_EQ(r.summary.end_reason, EndReason::impact);
      const ImpactEvent& ev = *r.summary.first_impact;
      // The located state is on the wall, and the time lies inside the
      // control period it was found in.
      const double speed = std::abs(ev.xdot.x());
      EXPECT_LT(std::abs(s.walls[0].signed_distance(ev.x)), 1e-9 * speed + 1e-13);
      const double period_start = static_cast<double>(ev.step) * s.simulation.dt;
      EXPECT_GE(ev.time, period_start);
      EXPECT_LE(ev.time, period_start + s.simulation.dt);
      // The last regular sample before it is still in free space.
      const Sample before = r.samples.at(r.samples.size() - 2);
      EXPECT_GT(s.walls[0].signed_distance(before.x), 0.0);
      EXPECT_LT(before.t, ev.time);
    }
  }
}

TEST(Simulate, ImpactTimeConvergesWithTheStep) {
  // A located impact converges in dt; a next-sample rule would be off by up
  // to dt. Baseline is smooth enough for this.
  Scenario s = paper_scenario(Preset::baseline);
  s.simulation.dt = 1e-4;
  const double fine = simulate(s).summary.first_impact->time;
  s.simulation.dt = 1e-3;
  const double coarse = simulate(s).summary.first_impact->time;
  EXPECT_NEAR(coarse, fine, 2e-5);
}

TEST(Simulate, ReboundObeysRestitutionAndEndsInSustainedContact) {
  Scenario s = paper_scenario(Preset::baseline);
  s.simulation.on_impact = OnImpact::rebound;
  s.simulation.duration = 3.0;
  const Result r = simulate(s);
  ASSERT_GE(r.summary.impact_count, 2) << to_string(r.summary.end_reason);
  EXPECT_EQ(r.summary.end_reason, EndReason::sustained_contact);
  ASSERT_EQ(r.impacts.size(), static_cast<std::size_t>(r.summary.impact_count));
  // eq. 25 after each jump.
  ArmData data(s.arm);
  for (const ImpactEvent& ev : r.impacts) {
    kinematics(s.arm, data, ev.theta);
    const Vec2 after = data.jacobian * (ev.theta_dot + ev.delta_theta_dot);
    EXPECT_NEAR(after.dot(s.walls[0].normal), -0.9 * ev.xdot.dot(s.walls[0].normal), 1e-9);
    EXPECT_GT(ev.impulse, 0.0);
  }
  for (std::size_t i = 1; i < r.impacts.size(); ++i) EXPECT_GT(r.impacts[i].time, r.impacts[i - 1].time);
}

// Review: the same wall given twice turned the rebounding run's end into a
// false "the integration diverged" (the second wall, not resting, was
// "crossed" at the rebound's own instant). Twice is once; a wall on the
// same line but elsewhere along it too, on both paths.
TEST(Simulate, AWallGivenTwiceIsHitAsOnce) {
  Scenario once = paper_scenario(Preset::baseline);
  once.simulation.on_impact = OnImpact::rebound;
  once.simulation.duration = 3.0;
  for (const Vec2& point : {once.walls[0].point, Vec2(once.walls[0].point.x(), 5.0)}) {
    Scenario twice = once;
    twice.walls.push_back(once.walls[0]);
    twice.walls[1].point = point;
    for (const DynamicsPath path : {DynamicsPath::fastest, DynamicsPath::generic}) {
      const Result a = simulate(once, nullptr, path), b = simulate(twice, nullptr, path);
      ASSERT_FALSE(b.summary.failure) << b.summary.failure->message;
      EXPECT_EQ(b.summary.end_reason, a.summary.end_reason);
      EXPECT_EQ(b.summary.end_time, a.summary.end_time);
      ASSERT_EQ(b.impacts.size(), a.impacts.size());
      ASSERT_GE(a.impacts.size(), 10u);
      for (std::size_t i = 0; i < a.impacts.size(); ++i) {
        EXPECT_EQ(b.impacts[i].time, a.impacts[i].time) << i;
        EXPECT_EQ(b.impacts[i].impulse, a.impacts[i].impulse) << i;
      }
    }
  }
}

TEST(Simulate, JumpMetricsAreEachImpactsVelocityJumpAndJointImpulse) {
  Scenario s = paper_scenario(Preset::baseline);
  s.simulation.on_impact = OnImpact::rebound;
  s.simulation.duration = 3.0;
  const Result r = simulate(s);
  ASSERT_GE(r.impacts.size(), 2u);
  ArmData data(s.arm);
  JointVec peak_jump = JointVec::Zero(3), peak_after = JointVec::Zero(3), peak_impulse = JointVec::Zero(3);
  for (const ImpactEvent& ev : r.impacts) {
    compute_all(s.arm, data, ev.theta, ev.theta_dot);
    // eq. 20 written as momentum: M Δθ̇ = Jᵀn F, the impulsive joint torque.
    const JointVec jtnf = data.jacobian.transpose() * s.walls[0].normal * ev.impulse;
    EXPECT_LT((ev.joint_impulse - jtnf).norm(), 1e-12 * (1 + jtnf.norm()));
    EXPECT_LT((data.mass * ev.delta_theta_dot - ev.joint_impulse).norm(), 1e-9 * (1 + jtnf.norm()));
    EXPECT_EQ(ev.theta_dot_after, ev.theta_dot + ev.delta_theta_dot);
    peak_jump = peak_jump.cwiseMax(ev.delta_theta_dot.cwiseAbs());
    peak_after = peak_after.cwiseMax(ev.theta_dot_after.cwiseAbs());
    peak_impulse = peak_impulse.cwiseMax(ev.joint_impulse.cwiseAbs());
  }
  EXPECT_EQ(r.summary.peak_abs_delta_theta_dot, peak_jump);
  EXPECT_EQ(r.summary.peak_abs_theta_dot_after, peak_after);
  EXPECT_EQ(r.summary.peak_abs_joint_impulse, peak_impulse);
  EXPECT_EQ(r.summary.impact_limit_exceedances, 0);  // no bounds set

  Scenario free = s;
  free.walls.clear();
  const Summary none = simulate(free).summary;
  EXPECT_EQ(none.peak_abs_delta_theta_dot.size(), 0);
  EXPECT_EQ(none.peak_abs_joint_impulse.size(), 0);
}

// The qp and robust presets' promise: every commanded torque within τL, on
// every arm, however tight its limits (issue 16, part 0: robust's null-space
// damping was added outside its κ bound; the torque QP now bounds the whole
// command); and qp meets the wall with less impulse than the baseline where
// the floor leaves room.
TEST(Simulate, QpAndRobustPresetsKeepEveryTorqueWithinItsLimitOnEveryArm) {
  std::vector<Scenario> arms;
  arms.push_back(paper_scenario(Preset::qp));
  Scenario tilted = paper_scenario(Preset::qp);
  tilted.walls[0].normal = Vec2(-0.9396926207859084, 0.3420201433256687);
  arms.push_back(tilted);
  arms.push_back(users_arm(Preset::qp));
  const std::size_t qp_arms = arms.size();
  for (std::size_t i = 0; i < qp_arms; ++i) {
    Scenario robust = arms[i];
    apply_preset(Preset::robust, robust.controller);
    arms.push_back(robust);
  }
  for (std::size_t i = 0; i < arms.size(); ++i) {
    SCOPED_TRACE("arm " + std::to_string(i % qp_arms) + (i < qp_arms ? " qp" : " robust"));
    ASSERT_TRUE(validate(arms[i]).empty());
    const Result r = simulate(arms[i]);
    ASSERT_NE(r.summary.end_reason, EndReason::failed) << (r.summary.failure ? r.summary.failure->message : "");
    EXPECT_EQ(r.summary.joint_limit_exceedances, 0);
    EXPECT_EQ(r.summary.joint_limit_exceedances_after_impact, 0);
    const JointVec& limit = arms[i].controller.torque_limit;
    EXPECT_LE((r.summary.peak_abs_tau.array() / limit.array()).maxCoeff(), 1.0);
    for (const Warning& w : r.summary.warnings) EXPECT_NE(w.code, WarningCode::torque_limit) << w.message;
  }
  const Result qp = simulate(arms[0]);
  const Result baseline = simulate(paper_scenario(Preset::baseline));
  ASSERT_TRUE(qp.summary.first_impact && baseline.summary.first_impact);
  EXPECT_LT(qp.summary.first_impact->impulse, baseline.summary.first_impact->impulse);
  EXPECT_GT(qp.summary.branches.with(Term::floor), 0);
  EXPECT_EQ(qp.summary.task_over_limit_periods, 0);
}

// The qp preset with impulse and joint-speed bounds on the paper scenario:
// its impact-ready constraints slow the approach so that the impact keeps
// them (to the one-period prediction's error: 2 %), the torques within
// their limits, on either path; without them the same run breaks them.
TEST(Simulate, TheQpPresetsImpactReadyConstraintsKeepTheImpactWithinItsBounds) {
  Scenario s = paper_scenario(Preset::qp);
  const Result free = simulate(s);
  ASSERT_TRUE(free.summary.first_impact);
  const JointVec free_impulse = free.summary.peak_abs_joint_impulse;
  const JointVec free_speed = free.summary.peak_abs_theta_dot_after;
  for (std::size_t i = 0; i < s.arm.links.size(); ++i) {
    s.arm.links[i].impulse_limit = 0.6 * free_impulse[static_cast<int>(i)];
    s.arm.links[i].impact_speed_limit = 0.8 * free_speed[static_cast<int>(i)];
  }
  ASSERT_TRUE(validate(s).empty());
  const Result ready = simulate(s);
  ASSERT_NE(ready.summary.end_reason, EndReason::failed);
  ASSERT_TRUE(ready.summary.first_impact) << "it still reaches the wall";
  for (int i = 0; i < 3; ++i) {
    SCOPED_TRACE("joint " + std::to_string(i + 1));
    const Link& l = s.arm.links[static_cast<std::size_t>(i)];
    EXPECT_LE(ready.summary.peak_abs_joint_impulse[i], 1.02 * l.impulse_limit);
    EXPECT_LE(ready.summary.peak_abs_theta_dot_after[i], 1.02 * l.impact_speed_limit);
  }
  EXPECT_EQ(ready.summary.joint_limit_exceedances, 0);
  EXPECT_LT(ready.summary.first_impact->impulse, 0.65 * free.summary.first_impact->impulse);
  EXPECT_GT(ready.summary.first_impact->time, free.summary.first_impact->time) << "a slower approach";
  // Without the bounds' constraints (the torque QP off: only counted) the
  // same run breaks them.
  Scenario counted = s;
  counted.controller.torque_qp = false;
  const Result over = simulate(counted);
  EXPECT_GT(over.summary.impact_limit_exceedances, 0);
  // The same on the generic path.
  Simulator generic_sim(s, DynamicsPath::generic);
  while (generic_sim.step()) {
  }
  const Result generic = generic_sim.take_result();
  ASSERT_TRUE(generic.summary.first_impact);
  EXPECT_NEAR(generic.summary.first_impact->impulse, ready.summary.first_impact->impulse,
              1e-12 * ready.summary.first_impact->impulse);
}

// The reported κ bound (eqs. 33-35 as printed) is computed only in the
// periods that record a sample at their start, and from the period's kept
// M and N where a sample comes after all (an impact): a run that records
// every 10th period has, at each of its samples, the bits of the run that
// records every one, and the same summary. Every preset, both paths, the
// zero-order hold with and without the hold prediction, the per-stage hold;
// stopped at the impact (whose sample comes within a period), rebounding,
// and run to the duration (whose last sample comes within a period too).
TEST(Simulate, TheReportedKappaBoundOfASparseRunIsTheFullRunsToTheBit) {
  std::vector<Scenario> scenarios;
  for (Preset p : kPresets) {
    // Stopped at the first impact (whose sample is the run's last, within
    // a period that records none at its start), and rebounding.
    Scenario rebounding = paper_scenario(p);
    rebounding.simulation.on_impact = OnImpact::rebound;
    rebounding.simulation.max_impacts = 4;
    rebounding.simulation.duration = 1.4;
    // The wall out of reach, to the duration: 1404 periods, the last of
    // which records no sample at its start.
    Scenario unreached = paper_scenario(p);
    unreached.walls[0].point = Vec2(10.0, 0.0);
    unreached.simulation.duration = 1.4037;
    for (const Scenario& s : {paper_scenario(p), rebounding, unreached}) {
      scenarios.push_back(s);
      Scenario predicted = s;
      predicted.controller.hold_prediction = true;
      scenarios.push_back(predicted);
      Scenario staged = s;
      staged.simulation.control_hold = ControlHold::per_stage;
      scenarios.push_back(staged);
    }
  }
  auto same_bits = [](double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0; };
  constexpr int kEvery = 10;
  int impact_samples = 0, finite_bounds = 0, to_duration = 0;
  for (std::size_t i = 0; i < scenarios.size(); ++i) {
    for (DynamicsPath path : {DynamicsPath::fastest, DynamicsPath::generic}) {
      SCOPED_TRACE("scenario " + std::to_string(i) + (path == DynamicsPath::generic ? ", generic" : ", fastest"));
      Scenario full = scenarios[i], sparse = scenarios[i];
      full.simulation.sample_every = 1;
      sparse.simulation.sample_every = kEvery;
      const Result a = simulate(full, nullptr, path), b = simulate(sparse, nullptr, path);
      ASSERT_TRUE(a.summary.impact_count >= 1 || a.summary.end_reason == EndReason::duration);
      EXPECT_EQ(a.summary.impact_count, b.summary.impact_count);
      ASSERT_TRUE(a.summary.kappa_max_initial.has_value() == b.summary.kappa_max_initial.has_value());
      if (a.summary.kappa_max_initial) {
        EXPECT_TRUE(same_bits(*a.summary.kappa_max_initial, *b.summary.kappa_max_initial));
      }
      // b's samples are a's at the same times: every 10th period's, the
      // impact's (stopped there), the last.
      std::size_t j = 0;
      for (std::size_t r = 0; r < b.samples.size(); ++r) {
        const SampleTable::Row y = b.samples.row(r);
        while (j < a.samples.size() && !same_bits(a.samples.row(j).t, y.t)) ++j;
        ASSERT_LT(j, a.samples.size()) << "no sample of the full run at t = " << y.t;
        const SampleTable::Row x = a.samples.row(j);
        EXPECT_TRUE(same_bits(x.kappa_max, y.kappa_max)) << "t = " << y.t << ": " << x.kappa_max << " against "
                                                         << y.kappa_max;
        EXPECT_TRUE(same_bits(x.kappa, y.kappa) && same_bits(x.h, y.h)) << "t = " << y.t;
        if (std::isfinite(y.kappa_max)) ++finite_bounds;
        ++j;
      }
      // The stopped run's last sample is its impact's: in a period whose
      // start recorded none (the bound kept, computed at the impact).
      if (b.summary.end_reason == EndReason::duration) {
        EXPECT_NE(b.summary.steps % kEvery, 0) << "the last period records a sample at its start";
        ++to_duration;
      }
      if (b.summary.end_reason == EndReason::impact) {
        ASSERT_TRUE(b.summary.first_impact.has_value());
        // Its period is the run's last, k = steps - 1.
        EXPECT_NE((b.summary.steps - 1) % kEvery, 0) << "the impact's period records a sample at its start";
        EXPECT_TRUE(same_bits(b.samples.row(b.samples.size() - 1).t, b.summary.first_impact->time));
        ++impact_samples;
      }
    }
  }
  EXPECT_EQ(impact_samples, 2 * 3 * static_cast<int>(std::size(kPresets)));
  EXPECT_EQ(to_duration, 2 * 3 * static_cast<int>(std::size(kPresets)));
  EXPECT_GT(finite_bounds, 0) << "some bound is finite: the test compares numbers, not only NaNs";
}

TEST(Simulate, EveryPresetRunsTheSameOnTheFixedSizeAndTheGenericPath) {
  // Arms of 2…7 joints, every preset: the paper's arm, the user's arm of
  // 4 links, and random arms with gravity, a tilted wall and rebounds.
  std::vector<Scenario> scenarios;
  std::mt19937 rng(11);
  for (Preset p : kPresets) {
    scenarios.push_back(paper_scenario(p));
    scenarios.push_back(users_arm(p));
    for (int n : {2, 5, 7}) {
      Scenario s = paper_scenario(p);
      s.arm = testing::random_arm(n, rng, true);
      double reach = 0.0;
      for (const Link& l : s.arm.links) reach += l.length;
      s.theta0 = JointVec::Constant(n, 2.4 / n);
      s.theta0[0] = 0.3;
      s.controller.torque_limit = JointVec::Constant(n, 400.0);
      s.walls[0].point = Vec2(0.85 * reach, 0.0);
      s.walls[0].normal = Vec2(-0.9659258262890683, 0.25881904510252074);
      s.trajectory.acceleration = Vec2(1.5, -0.5);
      s.simulation.on_impact = OnImpact::rebound;
      s.simulation.duration = 1.5;
      scenarios.push_back(s);
    }
  }
  // The per-stage hold (the controller in every RK4 stage) on the paper's
  // and the user's arm.
  const std::size_t zoh = scenarios.size();
  for (std::size_t i = 0; i < zoh; i += 5)
    for (std::size_t j : {i, i + 1}) {
      Scenario s = scenarios[j];
      s.simulation.control_hold = ControlHold::per_stage;
      scenarios.push_back(s);
    }
  int impacts = 0;
  for (std::size_t i = 0; i < scenarios.size(); ++i) {
    const Scenario& s = scenarios[i];
    SCOPED_TRACE("scenario " + std::to_string(i) + ", " + std::to_string(s.arm.dof()) + " joints, preset " +
                 std::string(to_string(kPresets[(i < zoh ? i : (i - zoh) / 2 * 5) / 5])) +
                 (i < zoh ? ", zero-order hold" : ", per-stage hold"));
    ASSERT_TRUE(validate(s).empty());
    Simulator fast_sim(s, DynamicsPath::fastest), generic_sim(s, DynamicsPath::generic);
    EXPECT_TRUE(fast_sim.fixed_size_dynamics());
    EXPECT_FALSE(generic_sim.fixed_size_dynamics());
    while (fast_sim.step()) {
    }
    while (generic_sim.step()) {
    }
    const Result fast = fast_sim.take_result(), generic = generic_sim.take_result();
    EXPECT_EQ(fast.summary.end_reason, generic.summary.end_reason);
    EXPECT_EQ(fast.summary.steps, generic.summary.steps);
    EXPECT_EQ(fast.summary.impact_count, generic.summary.impact_count);
    EXPECT_EQ(fast.summary.branches.periods, generic.summary.branches.periods);
    EXPECT_TRUE(same_vec("peak_abs_tau", fast.summary.peak_abs_tau, generic.summary.peak_abs_tau));
    ASSERT_EQ(fast.impacts.size(), generic.impacts.size());
    for (std::size_t k = 0; k < fast.impacts.size(); ++k) {
      EXPECT_TRUE(same_to_1e12(fast.impacts[k].time, generic.impacts[k].time)) << "impact " << k;
      EXPECT_TRUE(same_to_1e12(fast.impacts[k].impulse, generic.impacts[k].impulse)) << "impact " << k;
      EXPECT_TRUE(same_vec("theta_dot_after", fast.impacts[k].theta_dot_after, generic.impacts[k].theta_dot_after));
    }
    impacts += static_cast<int>(fast.impacts.size());
    ASSERT_EQ(fast.samples.size(), generic.samples.size());
    for (std::size_t k = 0; k < fast.samples.size(); ++k) {
      const Sample a = fast.samples.at(k), b = generic.samples.at(k);
      ASSERT_TRUE(same_to_1e12(a.t, b.t)) << "sample " << k;
      ASSERT_TRUE(same_vec("theta", a.theta, b.theta)) << "sample " << k;
      ASSERT_TRUE(same_vec("theta_dot", a.theta_dot, b.theta_dot)) << "sample " << k;
      ASSERT_TRUE(same_vec("theta_ddot", a.theta_ddot, b.theta_ddot)) << "sample " << k;
      ASSERT_TRUE(same_vec("tau", a.tau, b.tau)) << "sample " << k;
      ASSERT_TRUE(same_to_1e12(a.h, b.h)) << "sample " << k;
      ASSERT_EQ(a.terms, b.terms) << "sample " << k;
    }
  }
  EXPECT_GT(impacts, static_cast<int>(scenarios.size()));  // rebounds: more than one impact per run
}

// A QP solve that stops short (here: its iteration cap set to one step, a
// test-only knob) is counted and warned about; the paper's qp and robust
// runs and a qp run against low limits converge in every period.
TEST(Simulate, AQpSolveStoppedShortIsCountedAndWarnedAbout) {
  for (Preset preset : {Preset::qp, Preset::robust}) {
    Scenario s = paper_scenario(preset);
    const Result converged = simulate(s);
    EXPECT_EQ(converged.summary.qp_not_converged_periods, 0) << to_string(preset);
    for (const Warning& w : converged.summary.warnings) EXPECT_NE(w.code, WarningCode::qp_not_converged) << w.message;
  }
  Scenario low = paper_scenario(Preset::qp);
  low.controller.torque_limit = JointVec::Constant(3, 20.0);  // every period's QP at work
  EXPECT_EQ(simulate(low).summary.qp_not_converged_periods, 0);
  low.controller.qp_max_iterations = 1;
  const Result r = simulate(low);
  ASSERT_NE(r.summary.end_reason, EndReason::failed);
  EXPECT_GT(r.summary.qp_not_converged_periods, 0);
  EXPECT_LE(r.summary.peak_abs_tau.maxCoeff(), 20.0) << "what it stopped at is clipped to the limits";
  const auto w = std::find_if(r.summary.warnings.begin(), r.summary.warnings.end(),
                              [](const Warning& x) { return x.code == WarningCode::qp_not_converged; });
  ASSERT_NE(w, r.summary.warnings.end());
  EXPECT_EQ(w->periods, r.summary.qp_not_converged_periods);
  EXPECT_EQ(w->field, "controller.torque_qp");
  EXPECT_NE(w->message.find("stopped before its optimality conditions held"), std::string::npos) << w->message;
  EXPECT_LE(r.summary.qp_not_converged_periods, r.summary.steps) << "a period counts once";
  // With the torque evaluated at every RK4 stage, a stage's solve counts.
  low.simulation.control_hold = ControlHold::per_stage;
  const Result staged = simulate(low);
  EXPECT_GT(staged.summary.qp_not_converged_periods, 0);
  EXPECT_LE(staged.summary.qp_not_converged_periods, staged.summary.steps) << "a period counts once";
  low.controller.qp_max_iterations = 0;
  EXPECT_EQ(simulate(low).summary.qp_not_converged_periods, 0);
}

TEST(Simulate, WhereNoAdmissibleCommandTracksThePathTheQpSaysSo) {
  Scenario s = paper_scenario(Preset::qp);
  s.controller.torque_limit = JointVec::Constant(3, 20.0);  // far below what the path needs (~200 N·m)
  const Result r = simulate(s);
  ASSERT_NE(r.summary.end_reason, EndReason::failed);
  EXPECT_EQ(r.summary.joint_limit_exceedances, 0) << "the limits hold";
  EXPECT_LE(r.summary.peak_abs_tau.maxCoeff(), 20.0);
  EXPECT_GT(r.summary.task_over_limit_periods, 0);
  const auto w = std::find_if(r.summary.warnings.begin(), r.summary.warnings.end(),
                              [](const Warning& x) { return x.code == WarningCode::task_over_limit; });
  ASSERT_NE(w, r.summary.warnings.end());
  EXPECT_EQ(w->periods, r.summary.task_over_limit_periods);
  EXPECT_EQ(w->field, "controller.torque_limit");
  EXPECT_NE(w->message.find("no admissible command had it"), std::string::npos) << w->message;
}

TEST(Simulate, PlasticImpactIsSustainedContactAtOnce) {
  Scenario s = paper_scenario(Preset::baseline);
  s.simulation.on_impact = OnImpact::rebound;
  s.walls[0].restitution = 0.0;
  const Result r = simulate(s);
  EXPECT_EQ(r.summary.end_reason, EndReason::sustained_contact);
  EXPECT_GE(r.summary.impact_count, 1);
}

TEST(Simulate, RunsToDurationWithoutAWall) {
  Scenario s = paper_scenario(Preset::baseline);
  s.walls.clear();
  s.simulation.duration = 2.5;
  s.simulation.sample_every = 10;
  const Result r = simulate(s);
  EXPECT_EQ(r.summary.end_reason, EndReason::duration);
  EXPECT_EQ(r.summary.steps, 2500);
  EXPECT_EQ(r.samples.size(), 251u);
  EXPECT_NEAR(r.samples.at(250).t, 2.5, 1e-12);
  // It tracks the path to its end point (2, 0) and holds it.
  EXPECT_LT((r.samples.at(250).x - Vec2(2, 0)).norm(), 1e-3);
  EXPECT_LT(r.summary.max_tracking_error, 0.05);
}

TEST(Simulate, TwoLinkArmWorksAndSaysItIsNotRedundant) {
  Scenario s = paper_scenario(Preset::proposed);
  s.arm.links.pop_back();
  s.theta0 = degrees({150, -100});
  s.controller.torque_limit = JointVec::Constant(2, 1000.0);
  s.trajectory.acceleration = Vec2(1.0, -0.5);
  s.walls[0].point = Vec2(0.3, 0.0);
  const Result r = simulate(s);
  EXPECT_FALSE(r.summary.redundant);
  EXPECT_NE(r.summary.note.find("not redundant"), std::string::npos);
  EXPECT_NE(r.summary.end_reason, EndReason::failed)
      << (r.summary.failure ? r.summary.failure->message : "");
}

TEST(Simulate, SingularStartFailsNamingTheReason) {
  Scenario s = paper_scenario(Preset::baseline);
  s.theta0 = JointVec::Zero(3);  // outstretched along x: rank-one J
  s.walls.clear();
  s.controller.term_mode[Term::impact] = TermMode::off;
  const Result r = simulate(s);
  ASSERT_EQ(r.summary.end_reason, EndReason::failed);
  ASSERT_TRUE(r.summary.failure);
  EXPECT_EQ(r.summary.failure->kind, Failure::Kind::singular);
  EXPECT_EQ(r.summary.failure->step, 0);
  EXPECT_NE(r.summary.failure->message.find("sigma_min(J)"), std::string::npos);
  EXPECT_NE(r.summary.failure->message.find("step 0"), std::string::npos);
}

// Review: with singular_threshold 0 the same pose failed as "the command
// overflowed: lower controller.kappa ...".
TEST(Simulate, AZeroSigmaMinIsSingularWhateverTheThreshold) {
  Scenario s = paper_scenario(Preset::baseline);
  s.theta0 = JointVec::Zero(3);
  s.walls.clear();
  s.controller.term_mode[Term::impact] = TermMode::off;
  s.simulation.singular_threshold = 0.0;
  const Result r = simulate(s);
  ASSERT_TRUE(r.summary.failure);
  EXPECT_EQ(r.summary.failure->kind, Failure::Kind::singular) << r.summary.failure->message;
  EXPECT_NE(r.summary.failure->message.find("singular pose: sigma_min(J) = 0: the task cannot be resolved there"),
            std::string::npos)
      << r.summary.failure->message;
}

TEST(Simulate, BlowUpEndsAsNonFiniteNamingStepAndJoint) {
  Scenario s = paper_scenario(Preset::baseline);
  s.walls.clear();
  s.controller.kp = Vec2(1e300, 1e300);  // passes validation, overflows in the loop
  const Result r = simulate(s);
  ASSERT_EQ(r.summary.end_reason, EndReason::failed);
  EXPECT_EQ(r.summary.failure->kind, Failure::Kind::non_finite);
  EXPECT_GE(r.summary.failure->joint, 0);
  EXPECT_NE(r.summary.failure->message.find("at step"), std::string::npos);
  // A state or command that overflows from a finite one says what to lower.
  EXPECT_NE(r.summary.failure->message.find("lower controller.kappa (or kappa_mode: bounded), the gains"),
            std::string::npos)
      << r.summary.failure->message;
  // The command itself, at the first period: a velocity error times 1e308.
  s.controller.kp = Vec2(0, 0);
  s.controller.kv = Vec2(1e308, 1e308);
  s.theta_dot0 = JointVec::Constant(3, 1.0);
  const Result c = simulate(s);
  ASSERT_EQ(c.summary.end_reason, EndReason::failed);
  EXPECT_EQ(c.summary.failure->kind, Failure::Kind::non_finite);
  EXPECT_EQ(c.summary.failure->step, 0);
  EXPECT_NE(c.summary.failure->message.find("the command overflowed: lower controller.kappa"), std::string::npos)
      << c.summary.failure->message;
}

// Every sample carries x_d at its own instant: the period's target, the
// impact sample's its own.
TEST(Simulate, EverySampleCarriesThePlannedTargetAtItsInstant) {
  Scenario s = paper_scenario(Preset::baseline);
  s.simulation.on_impact = OnImpact::rebound;
  s.simulation.duration = 1.5;
  const Result r = simulate(s);
  ASSERT_GE(r.summary.impact_count, 1);
  const Vec2 start = tip_position(s.arm, s.theta0);
  ASSERT_GT(r.samples.size(), 100u);
  for (std::size_t i = 0; i < r.samples.size(); ++i) {
    const Sample x = r.samples.at(i);
    EXPECT_EQ(x.x_desired, s.trajectory.at(x.t, start).x) << "sample " << i << " at t = " << x.t;
  }
}

// Issue 7's numerical edge cases: each gives a result or a clear terminal status.
TEST(EdgeCases, AWallBehindTheMotionIsNeverReached) {
  Scenario s = paper_scenario(Preset::baseline);
  s.walls[0].point = Vec2(-2, 0);
  s.walls[0].normal = Vec2(1, 0);  // the tip starts in front of it and moves away
  const Result r = simulate(s);
  EXPECT_EQ(r.summary.end_reason, EndReason::duration);
  EXPECT_FALSE(r.summary.first_impact);
  EXPECT_EQ(r.summary.impact_count, 0);
}

TEST(EdgeCases, AZeroDurationTrajectoryHoldsTheArmStill) {
  Scenario s = paper_scenario(Preset::baseline);
  s.trajectory.duration = 0.0;
  const Result r = simulate(s);
  EXPECT_EQ(r.summary.end_reason, EndReason::duration);
  EXPECT_EQ(r.summary.peak_tau_norm, 0.0);
  EXPECT_LT(r.summary.max_tracking_error, 1e-12);
}

TEST(EdgeCases, KappaZeroIsTheBaselineAndHugeKappaFailsSayingWhatToLower) {
  const Result baseline = simulate(paper_scenario(Preset::baseline));
  Scenario s = paper_scenario(Preset::proposed);
  s.controller.kappa = 0.0;  // the impact term adds nothing: the baseline run
  const Result zero = simulate(s);
  ASSERT_TRUE(zero.summary.first_impact);
  EXPECT_NEAR(zero.summary.first_impact->impulse, baseline.summary.first_impact->impulse, 1e-9);

  // Fixed: the state explodes within a few periods. Whether the exploded
  // state first "crosses" the wall (diverged) or first overflows (non-finite)
  // is chance at 1e36 rad/s (the rounding of M decides it); either way the
  // run fails and says what to lower.
  s.controller.kappa = 1e12;
  const Result huge = simulate(s);
  ASSERT_EQ(huge.summary.end_reason, EndReason::failed);
  ASSERT_TRUE(huge.summary.failure);
  EXPECT_TRUE(huge.summary.failure->kind == Failure::Kind::diverged ||
              huge.summary.failure->kind == Failure::Kind::non_finite)
      << huge.summary.failure->message;
  EXPECT_NE(huge.summary.failure->message.find("lower controller.kappa"), std::string::npos)
      << huge.summary.failure->message;
  EXPECT_FALSE(huge.summary.first_impact) << "no impulse is reported from a diverged state";

  s.controller.kappa_mode = KappaMode::bounded;  // eq. 35 caps it every period
  const Result bounded = simulate(s);
  EXPECT_EQ(bounded.summary.end_reason, EndReason::impact);
  EXPECT_EQ(bounded.summary.norm_limit_exceedances, 0);
}

TEST(EdgeCases, GainsOfZeroStillReachTheWallAndGainsOf1e9EndNonFinite) {
  Scenario s = paper_scenario(Preset::baseline);
  s.controller.kp = Vec2(0, 0);
  s.controller.kv = Vec2(0, 0);  // feed-forward only
  const Result zero = simulate(s);
  EXPECT_EQ(zero.summary.end_reason, EndReason::impact);
  ASSERT_TRUE(zero.summary.first_impact);
  EXPECT_TRUE(std::isfinite(zero.summary.first_impact->impulse));

  s.controller.kp = Vec2(1e9, 1e9);
  s.controller.kv = Vec2(1e9, 1e9);  // far beyond what a 1 ms period can integrate
  const Result stiff = simulate(s);
  ASSERT_EQ(stiff.summary.end_reason, EndReason::failed);
  EXPECT_TRUE(stiff.summary.failure->kind == Failure::Kind::non_finite ||
              stiff.summary.failure->kind == Failure::Kind::diverged)
      << stiff.summary.failure->message;
  EXPECT_NE(stiff.summary.failure->message.find("lower controller.kappa"), std::string::npos)
      << stiff.summary.failure->message;
}

TEST(EdgeCases, PerfectlyElasticImpactDoublesTheMomentumChange) {
  Scenario s = paper_scenario(Preset::baseline);
  const double e09 = simulate(s).summary.first_impact->impulse;
  s.walls[0].restitution = 1.0;
  s.simulation.on_impact = OnImpact::rebound;
  const Result r = simulate(s);
  ASSERT_TRUE(r.summary.first_impact);
  EXPECT_NEAR(r.summary.first_impact->impulse, e09 * 2.0 / 1.9, 1e-9);  // eq. 27: (1 + e)
  EXPECT_NE(r.summary.end_reason, EndReason::failed);
  // The tip leaves the wall as fast as it came (eq. 25 with e = 1).
  const ImpactEvent& ev = *r.summary.first_impact;
  ArmData d(s.arm);
  kinematics(s.arm, d, ev.theta);
  const double before = s.walls[0].normal.dot(d.jacobian * ev.theta_dot);
  const double after = s.walls[0].normal.dot(d.jacobian * (ev.theta_dot + ev.delta_theta_dot));
  EXPECT_NEAR(after, -before, 1e-9);
}

TEST(Simulate, InvalidScenarioFailsBeforeTheFirstStep) {
  Scenario s = paper_scenario(Preset::baseline);
  s.theta0[1] = std::numeric_limits<double>::quiet_NaN();
  const Result r = simulate(s);
  ASSERT_EQ(r.summary.end_reason, EndReason::failed);
  EXPECT_EQ(r.summary.failure->kind, Failure::Kind::invalid_scenario);
  EXPECT_NE(r.summary.failure->message.find("initial.theta[1]"), std::string::npos);
  EXPECT_EQ(r.summary.steps, 0);
}

TEST(Simulate, ObserverSeesEverySampleAndCanCancel) {
  struct Counting : Observer {
    int samples = 0, impacts = 0;
    int stop_after = -1;
    void on_sample(const Sample&) override { ++samples; }
    void on_impact(const ImpactEvent&) override { ++impacts; }
    bool stop_requested() override { return stop_after >= 0 && samples >= stop_after; }
  };
  Counting all;
  const Result r = simulate(paper_scenario(Preset::baseline), &all);
  EXPECT_EQ(static_cast<std::size_t>(all.samples), r.samples.size());
  EXPECT_EQ(all.impacts, 1);
  Counting cancel;
  cancel.stop_after = 100;
  const Result c = simulate(paper_scenario(Preset::baseline), &cancel);
  EXPECT_EQ(c.summary.end_reason, EndReason::cancelled);
  EXPECT_EQ(c.samples.size(), 100u);
}

#ifdef IMPACTSIM_COUNT_MALLOC
long allocations_while_stepping(const Scenario& s, int max_steps, int* steps_done = nullptr) {
  Simulator sim(s);
  if (!sim.step()) return -1;  // warm-up
  g_mallocs = 0;
  g_count_mallocs = true;
  int steps = 0;
  while (steps < max_steps && sim.step()) ++steps;
  g_count_mallocs = false;
  if (steps_done) *steps_done = steps;
  return g_mallocs.load();
}

TEST(Simulate, StepLoopDoesNotAllocate) {
  for (Preset p : {Preset::baseline, Preset::proposed, Preset::qp}) {
    for (ControlHold hold : {ControlHold::zoh, ControlHold::per_stage}) {
      Scenario s = paper_scenario(p);
      s.simulation.control_hold = hold;
      int steps = 0;
      EXPECT_EQ(allocations_while_stepping(s, 3000, &steps), 0) << "preset " << to_string(p);
      EXPECT_GT(steps, 1000);  // up to and including the impact
    }
  }
  // The torque QP at work (τL = 300 N·m: both its null-space projection
  // and its box QP run) allocates nothing either.
  Scenario qp = paper_scenario(Preset::qp);
  qp.controller.torque_limit = JointVec::Constant(3, 300.0);
  int qp_steps = 0;
  EXPECT_EQ(allocations_while_stepping(qp, 3000, &qp_steps), 0);
  EXPECT_GT(simulate(qp).summary.task_over_limit_periods, 0) << "the box QP did run";
  // Rebounds record impact events without allocating either.
  Scenario rebound = paper_scenario(Preset::baseline);
  rebound.simulation.on_impact = OnImpact::rebound;
  rebound.simulation.duration = 3.0;
  EXPECT_EQ(allocations_while_stepping(rebound, 3000), 0);
  // And the largest arm.
  Scenario big = paper_scenario(Preset::proposed);
  big.arm.links.assign(kMaxJoints, Link::rod(0.1, 1.0));
  big.theta0 = JointVec::Constant(kMaxJoints, 0.15);
  big.controller.torque_limit = JointVec::Constant(kMaxJoints, 1000.0);
  big.walls[0].point = Vec2(5, 0);
  big.trajectory.acceleration = Vec2(0.2, -0.1);
  big.controller.kappa = 1.0;  // 1e4 is far beyond this light arm's kappa bound: it blows up
  int steps = 0;
  EXPECT_EQ(allocations_while_stepping(big, 200, &steps), 0);
  EXPECT_EQ(steps, 200);
}
#endif

TEST(Simulate, IntegratorsConvergeAtTheirOrder) {
  // With the controller evaluated at every stage the closed loop is a smooth
  // ODE: RK4's error at t = 0.5 s falls ≈ 16× per halving of dt, semi-implicit
  // Euler's ≈ 2×.
  auto final_theta = [](Integrator integ, double dt) {
    Scenario s = paper_scenario(Preset::min_norm);
    s.walls.clear();
    s.controller.term_mode[Term::impact] = TermMode::off;
    s.simulation.duration = 0.5;
    s.simulation.dt = dt;
    s.simulation.integrator = integ;
    s.simulation.control_hold = ControlHold::per_stage;
    const Result r = simulate(s);
    return JointVec(r.samples.at(r.samples.size() - 1).theta);
  };
  for (auto [integ, lo, hi] : {std::tuple{Integrator::rk4, 12.0, 20.0},
                               std::tuple{Integrator::semi_implicit_euler, 1.6, 2.5}}) {
    const JointVec ref = final_theta(integ, 0.5e-3 / 4);
    const double e1 = (final_theta(integ, 4e-3) - ref).norm();
    const double e2 = (final_theta(integ, 2e-3) - ref).norm();
    EXPECT_GT(e1 / e2, lo) << e1 << " " << e2;
    EXPECT_LT(e1 / e2, hi) << e1 << " " << e2;
  }
}

TEST(Simulate, TheFirstWallReachedIsHitWhateverItsIndex) {
  Scenario s = paper_scenario(Preset::baseline);
  const Wall floor{Vec2(0, 0.5), Vec2(0, 1), 0.5};  // reached later, at x = 1.25
  s.walls.push_back(floor);
  EXPECT_EQ(simulate(s).summary.first_impact->wall, 0);
  std::swap(s.walls[0], s.walls[1]);
  s.controller.impact_wall = 1;
  const Result r = simulate(s);
  EXPECT_EQ(r.summary.first_impact->wall, 1);
  EXPECT_NEAR(r.summary.first_impact->impulse, 135.351, 0.002);
}

TEST(Simulate, ArmsUpToTheLimitRunAndLargerOnesAreRejectedSafely) {
  Scenario s = paper_scenario(Preset::baseline);
  s.walls.clear();
  s.simulation.duration = 0.05;
  s.arm.links.assign(kMaxJoints, Link::rod(0.1, 1.0));
  s.theta0 = JointVec::Constant(kMaxJoints, 0.15);
  s.controller.torque_limit = JointVec::Constant(kMaxJoints, 1000.0);
  const Result r = simulate(s);
  EXPECT_EQ(r.summary.end_reason, EndReason::duration)
      << (r.summary.failure ? r.summary.failure->message : "");
  s.arm.links.push_back(Link::rod(0.1, 1.0));  // 33: beyond the fixed capacity
  const Result too_big = simulate(s);
  EXPECT_EQ(too_big.summary.end_reason, EndReason::failed);
  EXPECT_NE(too_big.summary.failure->message.find("arm.links"), std::string::npos);
  // On the generic path's stand-in workspace (not a fixed size's), ended
  // before any step.
  Simulator sim(s);
  EXPECT_TRUE(sim.finished());
  EXPECT_FALSE(sim.fixed_size_dynamics());
  EXPECT_FALSE(sim.step());
  EXPECT_EQ(sim.result().summary.steps, 0);
  StateQuery q;
  q.theta = JointVec::Zero(3);
  EXPECT_FALSE(evaluate_state(s, q).has_value());
}

}  // namespace
}  // namespace impactsim::core

namespace impactsim::core {
namespace {

}  // namespace
}  // namespace impactsim::core
