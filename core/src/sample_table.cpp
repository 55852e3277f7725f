#include "impactsim/core/sample_table.hpp"

#include <cmath>
#include <limits>

namespace impactsim::core {

void SampleTable::reset(int dof, std::size_t capacity) {
  dof_ = dof;
  for (auto* v : {&t_, &h_, &kappa_, &kappa_max_, &tau_norm_}) {
    v->clear();
    v->reserve(capacity);
  }
  terms_.clear();
  terms_.reserve(capacity);
  joint_.clear();
  joint_.reserve(capacity * 4 * static_cast<std::size_t>(dof));
  task_.clear();
  task_.reserve(capacity * 6);
}

void SampleTable::append(const Sample& s) {
  t_.push_back(s.t);
  h_.push_back(s.h);
  kappa_.push_back(s.kappa);
  kappa_max_.push_back(s.kappa_max.value_or(std::numeric_limits<double>::quiet_NaN()));
  tau_norm_.push_back(s.tau_norm);
  terms_.push_back(s.terms);
  // A row at once: one capacity check per column block, not one per value.
  for (const JointVec* v : {&s.theta, &s.theta_dot, &s.theta_ddot, &s.tau})
    joint_.insert(joint_.end(), v->data(), v->data() + dof_);
  const double task[6] = {s.x.x(), s.x.y(), s.xdot.x(), s.xdot.y(), s.x_desired.x(), s.x_desired.y()};
  task_.insert(task_.end(), task, task + 6);
}

Sample SampleTable::at(std::size_t i) const {
  Sample s;
  s.t = t_[i];
  s.h = h_[i];
  s.kappa = kappa_[i];
  if (!std::isnan(kappa_max_[i])) s.kappa_max = kappa_max_[i];
  s.tau_norm = tau_norm_[i];
  s.terms = terms_[i];
  const double* j = joint_.data() + i * 4 * static_cast<std::size_t>(dof_);
  JointVec* vs[] = {&s.theta, &s.theta_dot, &s.theta_ddot, &s.tau};
  for (JointVec* v : vs) {
    *v = Eigen::Map<const Eigen::VectorXd>(j, dof_);
    j += dof_;
  }
  const double* x = task_.data() + i * 6;
  s.x = Vec2(x[0], x[1]);
  s.xdot = Vec2(x[2], x[3]);
  s.x_desired = Vec2(x[4], x[5]);
  return s;
}

}  // namespace impactsim::core
