// The samples of a run: one row per recorded control period.
#pragma once

#include <cstdint>
#include <optional>
#include <vector>

#include "impactsim/core/null_space_terms.hpp"
#include "impactsim/core/types.hpp"

namespace impactsim::core {

struct Sample {
  double t = 0.0;
  JointVec theta, theta_dot, theta_ddot, tau;
  Vec2 x = Vec2::Zero(), xdot = Vec2::Zero(), x_desired = Vec2::Zero();
  double h = 0.0;
  double kappa = 0.0;
  std::optional<double> kappa_max;
  TermSet terms = 0;  // the null-space terms added
  double tau_norm = 0.0;
};

// Samples stored column by column, reserved up front, so recording them
// never allocates inside the step loop.
class SampleTable {
 public:
  void reset(int dof, std::size_t capacity);
  void append(const Sample& s);
  Sample at(std::size_t i) const;
  // Row i as stored, for bulk copies (schema::to_columns) that at() would
  // cost a Sample per row: its joint block is θ, θ̇, θ̈, τ (dof each), its
  // task block x, ẋ, x_d (2 each); kappa_max is NaN where there is none.
  struct Row {
    double t, h, kappa, kappa_max, tau_norm;
    TermSet terms;
    const double* joints;  // 4·dof
    const double* task;    // 6
  };
  Row row(std::size_t i) const {
    return Row{t_[i],      h_[i],      kappa_[i], kappa_max_[i], tau_norm_[i], terms_[i],
               joint_.data() + i * 4 * static_cast<std::size_t>(dof_), task_.data() + i * 6};
  }
  std::size_t size() const { return t_.size(); }
  int dof() const { return dof_; }

 private:
  int dof_ = 0;
  std::vector<double> t_, h_, kappa_, kappa_max_, tau_norm_;  // kappa_max_: NaN = none
  std::vector<TermSet> terms_;
  std::vector<double> joint_;        // 4·dof per row: θ, θ̇, θ̈, τ
  std::vector<double> task_;         // 6 per row: x, ẋ, x_d
};

}  // namespace impactsim::core
