#include "batch.hpp"

#include <gtest/gtest.h>

#include <sstream>

#include "impactsim/schema/convert.hpp"
#include "impactsim/schema/document.hpp"

namespace impactsim::client {
namespace {

v1::Scenario paper() {
  return schema::to_proto(core::paper_scenario(core::Preset::proposed));
}

TEST(Batch, AxisForms) {
  Axis a;
  std::string error;
  ASSERT_TRUE(parse_axis("controller.kappa=0:20000:11", a, error)) << error;
  EXPECT_EQ(a.path, "controller.kappa");
  ASSERT_EQ(a.values.size(), 11u);
  EXPECT_EQ(a.values.front(), "0");
  EXPECT_EQ(a.values[1], "2000");
  EXPECT_EQ(a.values.back(), "20000");
  ASSERT_TRUE(parse_axis("initial.theta_deg[2]=-0.01:0.01:21", a, error));
  EXPECT_EQ(a.values.size(), 21u);
  EXPECT_EQ(a.values[10], "0");
  ASSERT_TRUE(parse_axis("simulation.integrator=rk4,semi_implicit_euler", a, error));
  EXPECT_EQ(a.values, (std::vector<std::string>{"rk4", "semi_implicit_euler"}));
  for (const char* bad : {"kappa", "=1,2", "a=", "a=1:2", "a=1:2:0", "a=1:2:1.5", "a=1,,2"})
    EXPECT_FALSE(parse_axis(bad, a, error)) << bad;
}

TEST(Batch, GridIsTheCartesianProductFirstAxisSlowest) {
  const auto points = grid({{"a", {"1", "2"}}, {"b", {"x", "y", "z"}}});
  ASSERT_EQ(points.size(), 6u);
  EXPECT_EQ(points[0].assignments, (std::vector<std::string>{"a=1", "b=x"}));
  EXPECT_EQ(points[5].labels, (std::vector<std::string>{"2", "z"}));
}

TEST(Batch, VariantsResetTheTermsToThePresets) {
  const auto points = variants({"baseline", "proposed+controller.kappa_mode=bounded"});
  ASSERT_EQ(points.size(), 2u);
  EXPECT_EQ(points[1].labels[0], "proposed+controller.kappa_mode=bounded");
  EXPECT_EQ(points[1].assignments.back(), "controller.kappa_mode=bounded");
  v1::Scenario s = paper();  // explicit terms, as to_proto writes them
  const auto rows = run_local(s, variants({"min_norm", "baseline"}), 2);
  ASSERT_TRUE(rows[0].valid) << rows[0].error;
  EXPECT_EQ(rows[0].summary.branches().neither(), rows[0].summary.steps());
  EXPECT_GT(rows[1].summary.branches().torque_only(), 0);
  EXPECT_EQ(rows[1].summary.branches().both(), 0);
}

TEST(Batch, RunsMatchSingleRunsWhateverTheThreads) {
  const auto points = grid({{"simulation.dt", {"0.0005", "0.001", "0.002"}}});
  const auto one = run_local(paper(), points, 1);
  const auto two = run_local(paper(), points, 2);
  for (std::size_t i = 0; i < points.size(); ++i) {
    ASSERT_TRUE(one[i].valid);
    EXPECT_EQ(one[i].summary.SerializeAsString(), two[i].summary.SerializeAsString());
  }
  core::Scenario s = core::paper_scenario(core::Preset::proposed);
  s.simulation.dt = 0.002;
  EXPECT_EQ(one[2].summary.first_impact().impulse(), core::simulate(s).summary.first_impact->impulse);
}

TEST(Batch, InvalidPointsAreReportedNotDropped) {
  const auto rows = run_local(paper(), grid({{"simulation.dt", {"0.001", "-1", "abc"}}}), 2);
  ASSERT_EQ(rows.size(), 3u);
  EXPECT_TRUE(rows[0].valid);
  EXPECT_FALSE(rows[1].valid);
  EXPECT_NE(rows[1].error.find("simulation.dt: must be > 0"), std::string::npos) << rows[1].error;
  EXPECT_FALSE(rows[2].valid);
  std::ostringstream table, csv;
  print_table({"simulation.dt"}, rows, table);
  EXPECT_NE(table.str().find("invalid"), std::string::npos);
  write_csv({"simulation.dt"}, rows, csv);
  std::istringstream lines(csv.str());
  std::string line;
  int n = 0;
  while (std::getline(lines, line)) ++n;
  EXPECT_EQ(n, 4);
}

TEST(Batch, TableHasUnitsAndOneLinePerRow) {
  const auto rows = run_local(paper(), variants({"min_norm", "baseline", "proposed"}));
  std::ostringstream out;
  print_table({"variant"}, rows, out);
  const std::string t = out.str();
  for (const char* h : {"variant", "t_impact [s]", "H [1/kg]", "impulse [N*s]", "peak|tau1| [N*m]",
                        "peak|tau3| [N*m]", "over limit"})
    EXPECT_NE(t.find(h), std::string::npos) << h;
  EXPECT_EQ(std::count(t.begin(), t.end(), '\n'), 4);
  EXPECT_NE(t.find("135.351"), std::string::npos) << t;
}

}  // namespace
}  // namespace impactsim::client
