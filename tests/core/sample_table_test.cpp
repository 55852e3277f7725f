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

}  // namespace
}  // namespace impactsim::core
