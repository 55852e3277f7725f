#include "batch.hpp"

#include <gtest/gtest.h>

#include <sstream>

#include "impactsim/schema/convert.hpp"
#include "impactsim/schema/document.hpp"
#include "support/comma_locale.hpp"

namespace impactsim::client {
namespace {

v1::Scenario paper() {
  return schema::to_proto(core::paper_scenario(core::Preset::proposed));
}

TEST(Batch, AVariantIsItsPresetAsSetThenItsOverrides) {
  const auto points = variants({"baseline", "proposed+controller.kappa_mode=bounded"});
  ASSERT_EQ(points.size(), 2u);
  EXPECT_EQ(points[0].assignments, (std::vector<std::string>{"controller.preset=baseline"}));
  EXPECT_EQ(points[1].labels[0], "proposed+controller.kappa_mode=bounded");
  EXPECT_EQ(points[1].assignments,
            (std::vector<std::string>{"controller.preset=proposed", "controller.kappa_mode=bounded"}));
  const auto rows = run_local(paper(), variants({"min_norm", "baseline"}), 2);
  ASSERT_TRUE(rows[0].valid) << rows[0].error;
  ASSERT_EQ(rows[0].summary.branches_size(), 1);  // min_norm: never a term
  EXPECT_EQ(rows[0].summary.branches(0).terms(), 0u);
  EXPECT_EQ(rows[0].summary.branches(0).periods(), rows[0].summary.steps());
  std::int64_t torque = 0;
  for (const v1::BranchCount& b : rows[1].summary.branches()) {
    EXPECT_FALSE(core::contains(b.terms(), core::Term::impact)) << "baseline has no impact term";
    if (core::contains(b.terms(), core::Term::torque)) torque += b.periods();
  }
  EXPECT_GT(torque, 0);
}

// Review: a label's quotes were not doubled, so a CSV reader read another label.
TEST(Batch, CsvFieldsDoubleTheirQuotes) {
  EXPECT_EQ(csv_quoted("a\"b,c"), "\"a\"\"b,c\"");
  EXPECT_EQ(csv_quoted(""), "\"\"");
}

TEST(Batch, SaysWhenTheFileOverridesWhatThePresetsDecide) {
  v1::Scenario s = paper();
  std::ostringstream quiet, noted;
  note_preset_overrides(s, variants({"baseline", "robust"}), quiet);
  EXPECT_EQ(quiet.str(), "");
  s.mutable_controller()->set_kappa_mode(v1::KAPPA_MODE_FIXED);
  note_preset_overrides(s, variants({"baseline", "robust"}), noted);
  EXPECT_NE(noted.str().find("controller.kappa_mode"), std::string::npos) << noted.str();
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

// A row's error as a server gives it ends without a newline: the next
// row's, and whatever follows the table, still start on a line of their own.
TEST(Batch, EachInvalidRowsErrorEndsItsLine) {
  std::vector<BatchRow> rows(2);
  rows[0].labels = {"baseline"};
  rows[0].error = "rejected by the server";
  rows[1].labels = {"robust"};
  rows[1].error = "  walls[0].restitution: must be in [0, 1], got 1.5\n";
  std::ostringstream table;
  print_table({"variant"}, rows, table);
  EXPECT_NE(table.str().find("rejected by the server\ninvalid (robust):\n  walls[0]"), std::string::npos)
      << table.str();
  EXPECT_EQ(table.str().substr(table.str().size() - 5), " 1.5\n") << "one newline, not two";
}

TEST(Batch, TableHasUnitsAndOneLinePerRow) {
  const auto rows = run_local(paper(), variants({"min_norm", "baseline", "proposed"}));
  std::ostringstream out;
  print_table({"variant"}, rows, out);
  const std::string t = out.str();
  for (const char* h : {"variant", "t_impact [s]", "H [1/kg]", "impulse [N*s]", "peak|tau1| [N*m]",
                        "peak|tau3| [N*m]", "over limit", "warnings"})
    EXPECT_NE(t.find(h), std::string::npos) << h;
  std::istringstream lines(t);
  int table_lines = 0;
  for (std::string line; std::getline(lines, line);) table_lines += line.rfind("warning (", 0) == 0 ? 0 : 1;
  EXPECT_EQ(table_lines, 4) << t;
  EXPECT_NE(t.find("135.351"), std::string::npos) << t;
}

TEST(Batch, EveryRowGetsTheFloorAndItsShareAgainstTheBaselineVariant) {
  const auto rows = run_local(paper(), variants({"baseline", "robust", "min_norm"}));
  for (const BatchRow& r : rows) {
    ASSERT_TRUE(r.valid) << r.error;
    ASSERT_TRUE(r.summary.has_impulse_floor());
  }
  const double fb = rows[0].summary.first_impact().impulse(), floor = rows[0].summary.impulse_floor().impulse();
  const BatchRow* baseline = baseline_row(rows);
  ASSERT_EQ(baseline, &rows[0]);
  EXPECT_EQ(*share_of_reduction(baseline, rows[0]), 0.0);
  const double robust = rows[1].summary.first_impact().impulse();
  EXPECT_DOUBLE_EQ(*share_of_reduction(baseline, rows[1]), (fb - robust) / (fb - floor));
  EXPECT_LT(*share_of_reduction(baseline, rows[2]), 0.0);  // min_norm: worse than the baseline
  std::ostringstream table, csv;
  print_table({"variant"}, rows, table);
  EXPECT_NE(table.str().find("floor [N*s]"), std::string::npos);
  EXPECT_NE(table.str().find("share"), std::string::npos);
  char expected[32];
  std::snprintf(expected, sizeof expected, "%.1f %%", 100.0 * (fb - robust) / (fb - floor));
  EXPECT_NE(table.str().find(expected), std::string::npos) << table.str();
  write_csv({"variant"}, rows, csv);
  EXPECT_NE(csv.str().find("floor_impulse,share_of_reduction"), std::string::npos) << csv.str();
  // No baseline among the variants: no share.
  const auto without = run_local(paper(), variants({"proposed", "robust"}));
  EXPECT_EQ(baseline_row(without), nullptr);
  EXPECT_FALSE(share_of_reduction(baseline_row(without), without[0]));
  EXPECT_FALSE(share_of_reduction(baseline_row(without), without[1]));
}

TEST(Batch, EveryRowSaysHowManyWarningsItHasAndEachIsListed) {
  std::vector<BatchRow> rows(2);
  rows[0].labels = {"baseline"};
  rows[1].labels = {"proposed"};
  for (auto& r : rows) {
    r.valid = true;
    r.summary.set_end_reason(v1::END_REASON_IMPACT);
    r.summary.add_peak_abs_tau(1);
  }
  v1::Warning* w = rows[1].summary.add_warnings();
  w->set_code(v1::WARNING_CODE_IMPACT_OFF_PLAN);
  w->set_message("first impact 0.4 m from the planned contact point");
  std::ostringstream out;
  print_table({"variant"}, rows, out);
  EXPECT_NE(out.str().find("warning (proposed) impact_off_plan: first impact 0.4 m from the planned contact point"),
            std::string::npos) << out.str();
  std::ostringstream csv;
  write_csv({"variant"}, rows, csv);
  EXPECT_NE(csv.str().find(",\"impact_off_plan\","), std::string::npos) << csv.str();
  EXPECT_NE(csv.str().find("warnings,error"), std::string::npos) << csv.str();
}

TEST(Batch, CsvIsTheSameUnderACommaLocale) {
  auto rows = run_local(paper(), grid({{"simulation.dt", {"0.0005", "0.001"}}}), 1);
  ASSERT_EQ(rows.size(), 2u);
  rows[0].summary.set_norm_limit_exceedances(123456);  // would be grouped as 123.456
  std::ostringstream classic;
  write_csv({"simulation.dt"}, rows, classic);
  testing::CommaLocale comma;
  SCOPED_TRACE(comma.describe());
  std::ostringstream under_comma;
  write_csv({"simulation.dt"}, rows, under_comma);
  EXPECT_EQ(under_comma.str(), classic.str());
  EXPECT_NE(classic.str().find(",123456,"), std::string::npos) << classic.str();
}

}  // namespace
}  // namespace impactsim::client
