// Google Benchmark for the core: ns per control step for each preset, µs per
// whole paper scenario (to impact), the cost against the number of joints,
// and ms per impulse floor.
//   build/tests/core_bench --benchmark_min_time=0.5
#include <benchmark/benchmark.h>

#include "impactsim/core/controller.hpp"
#include "impactsim/core/impulse_floor.hpp"
#include "impactsim/core/run_health.hpp"
#include "impactsim/core/simulate.hpp"

namespace {

using namespace impactsim::core;

const Preset kPresets[] = {Preset::min_norm, Preset::baseline, Preset::proposed, Preset::robust, Preset::qp};

// The qp preset with the impact bounds of docs/impulse-floor.md's table
// (60 % of the unbounded run's impulsive joint torques, 80 % of its
// post-impact speeds): the impact-ready constraints bind near the wall.
Scenario impact_ready_scenario() {
  Scenario s = paper_scenario(Preset::qp);
  const double impulse[] = {6.15, 3.06, 9.07}, speed[] = {2.63, 1.49, 4.08};
  for (std::size_t i = 0; i < 3; ++i) {
    s.arm.links[i].impulse_limit = impulse[i];
    s.arm.links[i].impact_speed_limit = speed[i];
  }
  return s;
}

Scenario bench_scenario(Preset preset, bool impact_ready) {
  return impact_ready ? impact_ready_scenario() : paper_scenario(preset);
}

// One control period of the paper scenario; the run restarts at its end.
void control_step(benchmark::State& state, Preset preset, bool impact_ready) {
  const Scenario s = bench_scenario(preset, impact_ready);
  auto sim = std::make_unique<Simulator>(s);
  for (auto _ : state) {
    if (!sim->step()) {
      state.PauseTiming();
      sim = std::make_unique<Simulator>(s);
      state.ResumeTiming();
    }
  }
  state.SetItemsProcessed(state.iterations());
}

// The whole paper scenario, from θ0 to the impact (≈ 1184 periods).
void paper_scenario_run(benchmark::State& state, Preset preset, bool impact_ready) {
  const Scenario s = bench_scenario(preset, impact_ready);
  std::int64_t steps = 0;
  for (auto _ : state) {
    const Result r = simulate(s);
    steps = r.summary.steps;
    benchmark::DoNotOptimize(r.summary.first_impact);
  }
  state.counters["periods"] = static_cast<double>(steps);
}

// The paper baseline as a summaries-only sweep point runs it: a sample
// every 1000th period (the reported κ bound is then computed only there).
void paper_scenario_sparse(benchmark::State& state) {
  Scenario s = paper_scenario(Preset::baseline);
  s.simulation.sample_every = 1000;
  for (auto _ : state) {
    const Result r = simulate(s);
    benchmark::DoNotOptimize(r.summary.first_impact);
  }
}

// Control step cost against n: a chain of n links of total length 3 m,
// proposed controller, wall out of reach.
void control_step_dof(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  Scenario s = paper_scenario(Preset::proposed);
  s.arm.links.assign(n, Link::rod(3.0 / n, 30.0 / n));
  s.theta0 = JointVec::Constant(n, 2.0 / n);
  s.theta0[0] = 1.5;
  s.controller.torque_limit = JointVec::Constant(n, 1000.0);
  s.controller.kappa = 1.0;
  s.trajectory.acceleration = Vec2(0.1, -0.1);
  s.walls[0].point = Vec2(10.0, 0.0);
  auto sim = std::make_unique<Simulator>(s);
  for (auto _ : state) {
    if (!sim->step()) {
      state.PauseTiming();
      sim = std::make_unique<Simulator>(s);
      state.ResumeTiming();
    }
  }
  state.SetItemsProcessed(state.iterations());
}

// The planned path of the paper scenario (2001 samples of x_d, the walls'
// contacts), uncached: what a run pays for it once per trajectory, start,
// duration and walls (BM_PaperScenario, which repeats one scenario, finds it
// in plan_path's cache, as every point of a sweep over anything else does).
void plan_path_uncached_run(benchmark::State& state) {
  const Scenario s = paper_scenario(Preset::baseline);
  for (auto _ : state) {
    const PlannedPath p = plan_path_uncached(s);
    benchmark::DoNotOptimize(p.length);
  }
}

// The dynamics alone: kinematics, velocities, M, N and its factorization.
void compute_all_dof(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  ArmModel arm;
  arm.links.assign(n, Link::rod(1.0, 10.0));
  ArmData data(arm);
  const JointVec q = JointVec::Constant(n, 0.3), v = JointVec::Constant(n, 0.1);
  for (auto _ : state) {
    compute_all(arm, data, q, v);
    benchmark::DoNotOptimize(data.bias.data());
  }
}

// The impulse floor at one contact point, uncached: each iteration asks
// for a point of its own (the cache holds 64), on a chain of n links of
// total length 3 m.
void impulse_floor_dof(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  ArmModel arm;
  arm.links.assign(n, Link::rod(3.0 / n, 30.0 / n));
  static double y = 0.0;  // across repetitions too: never a point asked for before
  int evaluations = 0;
  for (auto _ : state) {
    y += 1e-9;  // a new point: never a cache hit
    const auto m = max_h_on_manifold(arm, Vec2(1.8, 0.3 + y), Vec2(-1.0, 0.0));
    evaluations = m ? m->evaluations : 0;
    benchmark::DoNotOptimize(m);
  }
  state.counters["H_evaluations"] = evaluations;
}

// The controller alone at one state whose command is far over the limits,
// with and without the torque QP (the difference is the QP's solve: the
// null-space projection onto the torque polytope when the task fits, the
// box QP when it does not).
void controller_qp(benchmark::State& state, bool qp, bool task_fits) {
  const ArmModel arm = ArmModel::paper();
  ArmData data(arm);
  JointVec q(3);
  q << 3.0, -1.4, -0.2;
  const JointVec qd = JointVec::Zero(3);
  compute_all(arm, data, q, qd);
  ControllerConfig cfg;
  cfg.term_mode[Term::impact] = TermMode::always;
  cfg.kappa = 5e5;
  cfg.torque_qp = qp;
  Controller c(arm, cfg, Vec2(-1, 0));
  TaskTarget target;
  target.x = data.joints.col(3) + (task_fits ? Vec2::Zero() : Vec2(3.0, 0.0));  // 3 m off: no admissible task
  target.xddot = Vec2(3, -2);
  ControlOutput out;
  for (auto _ : state) {
    c.compute(data, qd, data.joints.col(3), target, out);
    benchmark::DoNotOptimize(out.tau.data());
  }
}

int register_all = [] {
  for (Preset p : kPresets) {
    const std::string name(to_string(p));
    benchmark::RegisterBenchmark(("BM_ControlStep/" + name).c_str(), control_step, p, false);
    benchmark::RegisterBenchmark(("BM_PaperScenario/" + name).c_str(), paper_scenario_run, p, false)
        ->Unit(benchmark::kMicrosecond);
  }
  benchmark::RegisterBenchmark("BM_ControlStep/qp_impact_ready", control_step, Preset::qp, true);
  benchmark::RegisterBenchmark("BM_PaperScenario/qp_impact_ready", paper_scenario_run, Preset::qp, true)
      ->Unit(benchmark::kMicrosecond);
  benchmark::RegisterBenchmark("BM_PaperScenario/baseline_every_1000th_sample", paper_scenario_sparse)
      ->Unit(benchmark::kMicrosecond);
  benchmark::RegisterBenchmark("BM_ControlStepDof", control_step_dof)->Arg(3)->Arg(7)->Arg(15)->Arg(30);
  benchmark::RegisterBenchmark("BM_PlanPath/uncached", plan_path_uncached_run)->Unit(benchmark::kMicrosecond);
  benchmark::RegisterBenchmark("BM_ComputeAllDof", compute_all_dof)->Arg(3)->Arg(7)->Arg(15)->Arg(30);
  benchmark::RegisterBenchmark("BM_Controller/plain", controller_qp, false, true);
  benchmark::RegisterBenchmark("BM_Controller/torque_qp_null_space", controller_qp, true, true);
  benchmark::RegisterBenchmark("BM_Controller/torque_qp_box", controller_qp, true, false);
  benchmark::RegisterBenchmark("BM_ImpulseFloor", impulse_floor_dof)
      ->Arg(3)->Arg(4)->Arg(7)->Unit(benchmark::kMillisecond);
  return 0;
}();

}  // namespace

BENCHMARK_MAIN();
