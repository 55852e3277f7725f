// Scenario in, result out: the closed-loop simulation of one arm, one
// trajectory, any number of walls and one controller variant.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "impactsim/core/arm.hpp"
#include "impactsim/core/controller.hpp"
#include "impactsim/core/impact.hpp"
#include "impactsim/core/trajectory.hpp"

namespace impactsim::core {

enum class Integrator {
  rk4,                  // classical 4th-order Runge-Kutta over each control period
  semi_implicit_euler,  // θ̇ += dt·θ̈(θ, θ̇); θ += dt·θ̇
};

enum class ControlHold {
  zoh,        // τ computed once per control period and held (the default)
  per_stage,  // controller re-evaluated at every integrator stage
};

enum class OnImpact {
  stop,     // end at the first impact (the paper)
  rebound,  // apply Δθ̇ (eq. 20) and go on; record every later impact
};

struct SimulationConfig {
  double dt = 1.0e-3;        // control period, s
  Integrator integrator = Integrator::rk4;
  ControlHold control_hold = ControlHold::zoh;
  double duration = 2.0;     // simulated time, s
  OnImpact on_impact = OnImpact::stop;
  int sample_every = 1;      // record every k-th control period
  double singular_threshold = 1.0e-4;   // σmin(J) below this ends the run FAILED
  // Rebound: an impact slower than this along the normal, or one the tip
  // cannot leave within a control period, is sustained contact and ends the run.
  double contact_speed = 1.0e-3;  // m/s
  int max_impacts = 1000;
};

struct Scenario {
  std::string name;
  ArmModel arm = ArmModel::paper();
  JointVec theta0;      // rad
  JointVec theta_dot0;  // rad/s (empty: at rest)
  Trajectory trajectory;
  std::vector<Wall> walls;
  ControllerConfig controller;
  SimulationConfig simulation;
};

// One field-level problem with a scenario: "arm.links[1].length", "must be > 0, got -1".
struct ValidationIssue {
  std::string path;
  std::string message;
};
// Physical and structural rules that need no file format (the proto layer
// adds its own on top). Reports every problem, not just the first.
std::vector<ValidationIssue> validate(const Scenario& scenario);

enum class EndReason {
  impact,             // first impact with on_impact = stop
  duration,           // the scenario's duration was reached
  sustained_contact,  // on_impact = rebound and the tip stayed on a wall
  cancelled,          // the observer asked to stop
  failed,             // numerically bad or invalid; see Summary::failure
};
std::string_view to_string(EndReason reason);

struct Failure {
  // diverged: the integrated state is finite but no longer physical (the
  // tip "hits" a wall it is not on, or while moving away from it).
  enum class Kind { invalid_scenario, non_finite, singular, diverged };
  Kind kind = Kind::non_finite;
  std::string quantity;  // e.g. "theta", "tau", "sigma_min(J)"
  int joint = -1;        // -1 when not tied to one joint
  std::int64_t step = 0;
  double time = 0.0;
  std::string message;   // complete, human-readable
};
std::string_view to_string(Failure::Kind kind);

struct ImpactEvent {
  int wall = 0;
  std::int64_t step = 0;  // control period in which it happened
  double time = 0.0;      // located inside the period by root finding
  JointVec theta;
  JointVec theta_dot;      // just before
  JointVec delta_theta_dot;  // eq. 20
  Vec2 x = Vec2::Zero();
  Vec2 xdot = Vec2::Zero();  // just before
  double h = 0.0;            // eq. 28
  double impulse = 0.0;      // eq. 27, N·s
  double effective_mass = 0.0;  // 1/H, kg
};

struct Sample {
  double t = 0.0;
  JointVec theta, theta_dot, theta_ddot, tau;
  Vec2 x = Vec2::Zero(), xdot = Vec2::Zero(), x_desired = Vec2::Zero();
  double h = 0.0;
  double kappa = 0.0;
  std::optional<double> kappa_max;
  bool torque_added = false;
  bool impact_added = false;
  double tau_norm = 0.0;
};

// Samples stored column by column, reserved up front, so recording them
// never allocates inside the step loop.
class SampleTable {
 public:
  void reset(int dof, std::size_t capacity);
  void append(const Sample& s);
  Sample at(std::size_t i) const;
  std::size_t size() const { return t_.size(); }
  int dof() const { return dof_; }

 private:
  int dof_ = 0;
  std::vector<double> t_, h_, kappa_, kappa_max_, tau_norm_;  // kappa_max_: NaN = none
  std::vector<std::uint8_t> terms_;  // bit 0 torque, bit 1 impact
  std::vector<double> joint_;        // 4·dof per row: θ, θ̇, θ̈, τ
  std::vector<double> task_;         // 6 per row: x, ẋ, x_d
};

struct BranchCounts {
  std::int64_t neither = 0, torque_only = 0, impact_only = 0, both = 0;
};

struct Summary {
  EndReason end_reason = EndReason::duration;
  std::optional<Failure> failure;
  bool redundant = true;
  std::string note;           // e.g. that the arm is not redundant
  std::int64_t steps = 0;     // control periods computed
  double end_time = 0.0;
  int impact_count = 0;
  std::optional<ImpactEvent> first_impact;
  JointVec peak_abs_tau;      // per joint, before the first impact
  double peak_tau_norm = 0.0; // before the first impact
  double torque_limit_norm = 0.0;  // ‖τL‖
  std::int64_t norm_limit_exceedances = 0;   // periods with ‖τ‖ > ‖τL‖
  std::int64_t joint_limit_exceedances = 0;  // periods with some |τ_i| > τL_i
  double max_tracking_error = 0.0;           // max ‖x_d − x‖ before the first impact, m
  double max_null_speed = 0.0;               // max ‖θ̇h‖ before the first impact, rad/s
  BranchCounts branches;
  std::optional<double> kappa_max_initial;   // κmax at t = 0
};

struct Result {
  Summary summary;
  SampleTable samples;
  std::vector<ImpactEvent> impacts;
};

// Receives the run as it happens. Called on the simulating thread.
class Observer {
 public:
  virtual ~Observer() = default;
  virtual void on_sample(const Sample& /*sample*/) {}
  virtual void on_impact(const ImpactEvent& /*event*/) {}
  // Polled once per control period; true ends the run as `cancelled`.
  virtual bool stop_requested() { return false; }
};

// Step-wise runner: the server drives it period by period; simulate() runs
// it to the end. The scenario must outlive the simulator.
class Simulator {
 public:
  explicit Simulator(const Scenario& scenario);
  ~Simulator();
  Simulator(Simulator&&) noexcept;
  Simulator& operator=(Simulator&&) noexcept;

  // Advances one control period. Returns false once the run has ended.
  bool step(Observer* observer = nullptr);
  bool finished() const;
  double time() const;
  double progress() const;  // 0..1 of the scenario's duration
  const Result& result() const;
  Result take_result();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

Result simulate(const Scenario& scenario, Observer* observer = nullptr);

// The numerical example of Section 5 with NOTES.md's resolutions: the paper's
// arm from θ0 = [180°, −90°, 0°], bang-bang ẍd = ±[3, −2] over T = 2 s, the
// wall x = 1 with n = [−1, 0] and e = 0.9, κ = 10⁴, 1 kHz, RK4 + ZOH.
Scenario paper_scenario(Preset preset);

// The controller at one state, without simulating (impactctl eval).
struct StateQuery {
  JointVec theta, theta_dot;
  TaskTarget target;
};
struct StateEvaluation {
  JointMat mass;
  JointVec bias;
  TaskJointMat jacobian;
  Vec2 jdot_qdot = Vec2::Zero();
  Vec2 x = Vec2::Zero();
  ControlOutput control;
};
// nullopt unless validate(scenario) is empty and the query has one θ (and,
// if given, one θ̇) per joint.
std::optional<StateEvaluation> evaluate_state(const Scenario& scenario, const StateQuery& query);

}  // namespace impactsim::core
