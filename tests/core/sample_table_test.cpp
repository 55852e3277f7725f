#include "impactsim/core/sample_table.hpp"

#include <gtest/gtest.h>

#include <cmath>

namespace impactsim::core {
namespace {

TEST(SampleTable, RowsComeBackAsTheyWentIn) {
  SampleTable table;
  table.reset(3, 2);
  Sample a;
  a.t = 0.5;
  a.theta = JointVec::Constant(3, 1.0);
  a.theta_dot = JointVec::Constant(3, 2.0);
  a.theta_ddot = JointVec::Constant(3, 3.0);
  a.tau = JointVec::Constant(3, 4.0);
  a.x = Vec2(1, 2);
  a.xdot = Vec2(3, 4);
  a.x_desired = Vec2(5, 6);
  a.h = 0.1;
  a.kappa = 7.0;
  a.kappa_max = 9.0;
  a.terms = term_bit(Term::torque) | term_bit(Term::damping);
  a.tau_norm = 6.9;
  Sample b = a;
  b.t = 0.6;
  b.kappa_max.reset();
  b.terms = 0;
  table.append(a);
  table.append(b);
  ASSERT_EQ(table.size(), 2u);
  EXPECT_EQ(table.dof(), 3);
  const Sample ra = table.at(0), rb = table.at(1);
  EXPECT_EQ(ra.t, 0.5);
  EXPECT_EQ(ra.theta, a.theta);
  EXPECT_EQ(ra.tau, a.tau);
  EXPECT_EQ(ra.x_desired, a.x_desired);
  EXPECT_EQ(ra.kappa_max, 9.0);
  EXPECT_EQ(ra.terms, a.terms);
  EXPECT_FALSE(rb.kappa_max);
  EXPECT_EQ(rb.terms, 0u);
  EXPECT_EQ(rb.t, 0.6);

  // The stored row: the same values in their blocks.
  a.theta << 1, 2, 3;
  a.tau << -1, -2, -3;
  table.append(a);
  const SampleTable::Row row = table.row(2);
  EXPECT_EQ(row.t, 0.5);
  EXPECT_EQ(row.h, 0.1);
  EXPECT_EQ(row.kappa, 7.0);
  EXPECT_EQ(row.kappa_max, 9.0);
  EXPECT_EQ(row.tau_norm, 6.9);
  EXPECT_EQ(row.terms, a.terms);
  const double joints[12] = {1, 2, 3, 2, 2, 2, 3, 3, 3, -1, -2, -3};
  for (int k = 0; k < 12; ++k) EXPECT_EQ(row.joints[k], joints[k]) << k;
  const double task[6] = {1, 2, 3, 4, 5, 6};
  for (int k = 0; k < 6; ++k) EXPECT_EQ(row.task[k], task[k]) << k;
  EXPECT_TRUE(std::isnan(table.row(1).kappa_max)) << "none: NaN";
}


// A row of dof 2 whose every value is `base` plus its place in the row.
Sample numbered(double base) {
  Sample s;
  s.t = base;
  s.theta = JointVec::Constant(2, base + 1);
  s.theta_dot = JointVec::Constant(2, base + 2);
  s.theta_ddot = JointVec::Constant(2, base + 3);
  s.tau = JointVec::Constant(2, base + 4);
  s.x = Vec2(base + 5, base + 6);
  s.xdot = Vec2(base + 7, base + 8);
  s.x_desired = Vec2(base + 9, base + 10);
  s.h = base + 11;
  s.kappa = base + 12;
  s.kappa_max = base + 13;
  s.terms = static_cast<TermSet>(static_cast<std::size_t>(base) % kTermSetCount);
  s.tau_norm = base + 14;
  return s;
}

void expect_numbered(const SampleTable& table, std::size_t rows) {
  ASSERT_EQ(table.size(), rows);
  for (std::size_t i = 0; i < rows; ++i) {
    const double base = 100.0 * static_cast<double>(i);
    const Sample want = numbered(base), got = table.at(i);
    EXPECT_EQ(got.t, want.t) << i;
    EXPECT_EQ(got.theta, want.theta) << i;
    EXPECT_EQ(got.theta_dot, want.theta_dot) << i;
    EXPECT_EQ(got.theta_ddot, want.theta_ddot) << i;
    EXPECT_EQ(got.tau, want.tau) << i;
    EXPECT_EQ(got.x, want.x) << i;
    EXPECT_EQ(got.xdot, want.xdot) << i;
    EXPECT_EQ(got.x_desired, want.x_desired) << i;
    EXPECT_EQ(got.h, want.h) << i;
    EXPECT_EQ(got.kappa, want.kappa) << i;
    EXPECT_EQ(got.kappa_max, want.kappa_max) << i;
    EXPECT_EQ(got.terms, want.terms) << i;
    EXPECT_EQ(got.tau_norm, want.tau_norm) << i;
  }
}

// Rows beyond the reservation grow the table, keeping every row; a copy
// holds the same rows and grows on its own; a move leaves an empty table
// that takes rows again.
TEST(SampleTable, GrowsCopiesAndMovesEveryRow) {
  SampleTable table;
  table.reset(2, 3);
  for (int i = 0; i < 40; ++i) table.append(numbered(100.0 * i));
  expect_numbered(table, 40);

  SampleTable copy(table);
  expect_numbered(copy, 40);
  copy.append(numbered(4000.0));
  expect_numbered(copy, 41);
  expect_numbered(table, 40);  // the original is its own
  SampleTable assigned;
  assigned = table;
  expect_numbered(assigned, 40);
  assigned = SampleTable();
  EXPECT_EQ(assigned.size(), 0u);

  SampleTable moved(std::move(table));
  expect_numbered(moved, 40);
  EXPECT_EQ(table.size(), 0u);  // NOLINT(bugprone-use-after-move): the moved-from state is specified
  table.reset(2, 0);
  table.append(numbered(0.0));
  expect_numbered(table, 1);
  SampleTable target;
  target = std::move(moved);
  expect_numbered(target, 40);
  EXPECT_EQ(moved.size(), 0u);  // NOLINT(bugprone-use-after-move)

  // Assigned to itself, by copy or by move, it keeps its rows.
  SampleTable& same = target;
  target = same;
  expect_numbered(target, 40);
  target = std::move(same);
  expect_numbered(target, 40);

  // A copy of an empty table is empty and takes rows.
  const SampleTable empty;
  SampleTable empty_copy(empty);
  EXPECT_EQ(empty_copy.size(), 0u);
  empty_copy.reset(2, 0);
  empty_copy.append(numbered(0.0));
  expect_numbered(empty_copy, 1);

  // Reset to another dof, it starts over with rows of that width.
  target.reset(3, 1);
  EXPECT_EQ(target.size(), 0u);
  EXPECT_EQ(target.dof(), 3);
  Sample three = numbered(0.0);
  for (JointVec* v : {&three.theta, &three.theta_dot, &three.theta_ddot, &three.tau}) {
    const double first = (*v)[0];
    *v = JointVec::LinSpaced(3, first, first + 0.5);
  }
  for (int i = 0; i < 3; ++i) target.append(three);
  ASSERT_EQ(target.size(), 3u);
  for (std::size_t i = 0; i < 3; ++i) {
    const Sample got = target.at(i);
    EXPECT_EQ(got.theta, three.theta) << i;
    EXPECT_EQ(got.theta_dot, three.theta_dot) << i;
    EXPECT_EQ(got.theta_ddot, three.theta_ddot) << i;
    EXPECT_EQ(got.tau, three.tau) << i;
    EXPECT_EQ(got.x_desired, three.x_desired) << i;
  }
}

}  // namespace
}  // namespace impactsim::core
