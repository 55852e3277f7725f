#include "impactsim/core/sample_table.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>

namespace impactsim::core {

void SampleTable::reallocate(std::size_t capacity) {
  for (Column<double>* c : {&t_, &h_, &kappa_, &kappa_max_, &tau_norm_}) c->reallocate(size_, capacity);
  terms_.reallocate(size_, capacity);
  joint_.reallocate(size_ * joint_width(), capacity * joint_width());
  task_.reallocate(size_ * kTaskWidth, capacity * kTaskWidth);
  capacity_ = capacity;
}

// reset and copy_from empty the table before they reallocate: if an
// allocation throws half way, the table is empty and its next append
// reallocates every column.
void SampleTable::reset(int dof, std::size_t capacity) {
  dof_ = dof;
  size_ = 0;
  capacity_ = 0;
  reallocate(capacity);
}

void SampleTable::copy_from(const SampleTable& o) {
  dof_ = o.dof_;
  size_ = 0;
  capacity_ = 0;
  reallocate(o.size_);  // a copy is not grown: room for its rows only
  size_ = o.size_;
  auto copy = [](auto& dst, const auto& src, std::size_t count) {
    if (count > 0) std::memcpy(dst.data.get(), src.data.get(), count * sizeof(dst.data[0]));
  };
  for (auto [dst, src] : {std::pair{&t_, &o.t_}, {&h_, &o.h_}, {&kappa_, &o.kappa_}, {&kappa_max_, &o.kappa_max_},
                          {&tau_norm_, &o.tau_norm_}})
    copy(*dst, *src, size_);
  copy(terms_, o.terms_, size_);
  copy(joint_, o.joint_, size_ * joint_width());
  copy(task_, o.task_, size_ * kTaskWidth);
}

SampleTable& SampleTable::operator=(SampleTable&& o) noexcept {
  if (this == &o) return *this;
  dof_ = std::exchange(o.dof_, 0);
  size_ = std::exchange(o.size_, 0);
  capacity_ = std::exchange(o.capacity_, 0);
  for (auto [dst, src] : {std::pair{&t_, &o.t_}, {&h_, &o.h_}, {&kappa_, &o.kappa_}, {&kappa_max_, &o.kappa_max_},
                          {&tau_norm_, &o.tau_norm_}, {&joint_, &o.joint_}, {&task_, &o.task_}})
    dst->data = std::move(src->data);
  terms_.data = std::move(o.terms_.data);
  return *this;
}

void SampleTable::append(const Sample& s) {
  if (size_ == capacity_) reallocate(std::max<std::size_t>(16, 2 * capacity_));
  const std::size_t i = size_++;
  t_.data[i] = s.t;
  h_.data[i] = s.h;
  kappa_.data[i] = s.kappa;
  kappa_max_.data[i] = s.kappa_max.value_or(std::numeric_limits<double>::quiet_NaN());
  tau_norm_.data[i] = s.tau_norm;
  terms_.data[i] = s.terms;
  // The four joint blocks in one loop (a memcpy per block costs a call each
  // for a few values).
  double* j = joint_.data.get() + i * joint_width();
  const int n = dof_;
  for (int k = 0; k < n; ++k) {
    j[k] = s.theta[k];
    j[n + k] = s.theta_dot[k];
    j[2 * n + k] = s.theta_ddot[k];
    j[3 * n + k] = s.tau[k];
  }
  double* x = task_.data.get() + i * kTaskWidth;
  x[0] = s.x.x();
  x[1] = s.x.y();
  x[2] = s.xdot.x();
  x[3] = s.xdot.y();
  x[4] = s.x_desired.x();
  x[5] = s.x_desired.y();
}

Sample SampleTable::at(std::size_t i) const {
  const Row r = row(i);
  Sample s;
  s.t = r.t;
  s.h = r.h;
  s.kappa = r.kappa;
  if (!std::isnan(r.kappa_max)) s.kappa_max = r.kappa_max;
  s.tau_norm = r.tau_norm;
  s.terms = r.terms;
  const double* j = r.joints;
  for (JointVec* v : {&s.theta, &s.theta_dot, &s.theta_ddot, &s.tau}) {
    *v = Eigen::Map<const Eigen::VectorXd>(j, dof_);
    j += dof_;
  }
  s.x = Vec2(r.task[0], r.task[1]);
  s.xdot = Vec2(r.task[2], r.task[3]);
  s.x_desired = Vec2(r.task[4], r.task[5]);
  return s;
}

}  // namespace impactsim::core
