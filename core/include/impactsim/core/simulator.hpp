// Scenario in, result out: the closed-loop simulation of one scenario, period
// by period.
#pragma once

#include <memory>

#include "impactsim/core/plant.hpp"
#include "impactsim/core/result.hpp"
#include "impactsim/core/scenario.hpp"

namespace impactsim::core {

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
  // `path`: the arm's dynamics and the controller on the compile-time-sized
  // path where the arm's size has one (the default), or always on the
  // generic one. Both give the same run to round-off (plant.hpp,
  // controller.hpp).
  explicit Simulator(const Scenario& scenario, DynamicsPath path = DynamicsPath::fastest);
  ~Simulator();
  Simulator(Simulator&&) noexcept;
  Simulator& operator=(Simulator&&) noexcept;

  // Advances one control period. Returns false once the run has ended.
  bool step(Observer* observer = nullptr);
  bool finished() const;
  double time() const;
  double progress() const;  // 0..1 of the scenario's duration
  // The result so far; once finished, with its run-health warnings.
  const Result& result() const;
  Result take_result();
  // True when the run's dynamics and controller are on the compile-time-sized path.
  bool fixed_size_dynamics() const;

  // The run behind it, compiled at each size (simulator.cpp): nameable so
  // that every size's loop can derive from it, opaque to everyone else.
  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
};

Result simulate(const Scenario& scenario, Observer* observer = nullptr,
                DynamicsPath path = DynamicsPath::fastest);

}  // namespace impactsim::core
