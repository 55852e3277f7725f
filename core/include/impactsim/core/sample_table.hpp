// The samples of a run: one row per recorded control period.
#pragma once

#include <cstdint>
#include <cstring>
#include <memory>
#include <optional>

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
// never allocates inside the step loop: a row within the reservation is one
// capacity check and its values' stores.
class SampleTable {
 public:
  SampleTable() = default;
  SampleTable(const SampleTable& o) { copy_from(o); }
  SampleTable& operator=(const SampleTable& o) {
    if (this != &o) copy_from(o);
    return *this;
  }
  SampleTable(SampleTable&& o) noexcept { *this = std::move(o); }
  SampleTable& operator=(SampleTable&& o) noexcept;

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
    return Row{t_.data[i], h_.data[i], kappa_.data[i], kappa_max_.data[i], tau_norm_.data[i], terms_.data[i],
               joint_.data.get() + i * joint_width(), task_.data.get() + i * kTaskWidth};
  }
  std::size_t size() const { return size_; }
  int dof() const { return dof_; }

 private:
  // One column's storage: its capacity allocated but not touched (new T[]
  // of a trivial T leaves it uninitialised), so that reserving a run's rows
  // costs no page until a row is written; rows are counted by the table.
  template <typename T>
  struct Column {
    std::unique_ptr<T[]> data;
    // The first `keep` values into new storage of `capacity` values.
    void reallocate(std::size_t keep, std::size_t capacity) {
      std::unique_ptr<T[]> fresh(new T[capacity]);
      if (keep > 0) std::memcpy(fresh.get(), data.get(), keep * sizeof(T));
      data = std::move(fresh);
    }
  };
  // Values per row of the joint block (θ, θ̇, θ̈, τ) and of the task block.
  std::size_t joint_width() const { return 4 * static_cast<std::size_t>(dof_); }
  static constexpr std::size_t kTaskWidth = 6;
  void reallocate(std::size_t capacity);
  void copy_from(const SampleTable& o);

  int dof_ = 0;
  std::size_t size_ = 0, capacity_ = 0;
  Column<double> t_, h_, kappa_, kappa_max_, tau_norm_;  // kappa_max_: NaN = none
  Column<TermSet> terms_;
  Column<double> joint_;  // joint_width() per row: θ, θ̇, θ̈, τ
  Column<double> task_;   // 6 per row: x, ẋ, x_d
};

}  // namespace impactsim::core
