#include "report.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <sstream>

#include "impactsim/core/simulate.hpp"
#include "impactsim/schema/convert.hpp"
#include "support/comma_locale.hpp"

namespace impactsim::client {
namespace {

v1::Result paper_result(core::Preset preset) {
  const core::Scenario s = core::paper_scenario(preset);
  v1::Result r;
  schema::to_proto(core::simulate(s), s.name, r);
  return r;
}

TEST(Report, SummaryShowsTheImpactAndTheTorques) {
  const v1::Result r = paper_result(core::Preset::baseline);
  const std::string text = format_summary(r.summary());
  EXPECT_NE(text.find("paper-baseline (3 joints, redundant)"), std::string::npos) << text;
  EXPECT_NE(text.find("impact at t = 1.18"), std::string::npos) << text;
  EXPECT_NE(text.find("impulse         135.351 N*s"), std::string::npos) << text;
  EXPECT_NE(text.find("H at impact"), std::string::npos);
  EXPECT_NE(text.find("[204.5, 48.9, 14.7] N*m"), std::string::npos) << text;
  // The branch histogram, by the sets taken: none and the torque term alone.
  EXPECT_NE(text.find("terms added     none "), std::string::npos) << text;
  EXPECT_NE(text.find(", torque 450"), std::string::npos) << text;
  EXPECT_EQ(text.find("+impact"), std::string::npos) << "baseline never adds the impact term";
}

TEST(Report, SummaryShowsTheJumpMetricsAndTheImpulseFloor) {
  const v1::Result r = paper_result(core::Preset::baseline);
  const std::string text = format_summary(r.summary());
  EXPECT_NE(text.find("impact jump     max |dtheta_dot| ["), std::string::npos) << text;
  EXPECT_NE(text.find("N*m*s per joint"), std::string::npos) << text;
  ASSERT_TRUE(r.summary().has_impulse_floor());
  EXPECT_NE(text.find("impulse floor   13.6"), std::string::npos) << text;
  EXPECT_NE(text.find("global to a 0.5 deg scan"), std::string::npos) << text;
  char ratio[32];
  std::snprintf(ratio, sizeof ratio, "%.3f x the floor",
                r.summary().first_impact().impulse() / r.summary().impulse_floor().impulse());
  EXPECT_NE(text.find(ratio), std::string::npos) << text;
}

TEST(Report, WarningsHaveTheirOwnSectionWithCodeAndMessage) {
  v1::Result r = paper_result(core::Preset::baseline);
  r.mutable_summary()->clear_warnings();  // whatever core finds: the rendering is tested
  EXPECT_EQ(format_summary(r.summary()).find("warnings"), std::string::npos) << "none: no section";
  v1::Warning* w = r.mutable_summary()->add_warnings();
  w->set_code(v1::WARNING_CODE_KAPPA_OVER_BOUND);
  w->set_message("kappa = 10000 is above kappa_max(t=0) = 15.4");
  const std::string text = format_summary(r.summary());
  EXPECT_NE(text.find("warnings        1\n  kappa_over_bound: kappa = 10000 is above kappa_max(t=0) = 15.4\n"),
            std::string::npos) << text;
  // A failed run lists its warnings too.
  v1::Summary failed;
  failed.set_end_reason(v1::END_REASON_FAILED);
  *failed.add_warnings() = *w;
  EXPECT_NE(format_summary(failed).find("kappa_over_bound"), std::string::npos);
}

TEST(Report, FailedRunShowsTheMessageOnly) {
  v1::Summary s;
  s.set_end_reason(v1::END_REASON_FAILED);
  s.mutable_failure()->set_message("singular pose: sigma_min(J) = 0 at step 0 (t = 0 s)");
  s.set_dof(3);
  const std::string text = format_summary(s);
  EXPECT_NE(text.find("FAILED: singular pose"), std::string::npos);
  EXPECT_EQ(text.find("impulse"), std::string::npos);
}

TEST(Report, NotRedundantIsSaid) {
  v1::Summary s;
  s.set_dof(2);
  s.set_redundant(false);
  s.set_note("the arm is not redundant");
  EXPECT_NE(format_summary(s).find("NOT redundant"), std::string::npos);
}

TEST(Report, CsvHasOneRowPerSampleAndAColumnPerQuantity) {
  const v1::Result r = paper_result(core::Preset::proposed);
  std::ostringstream csv;
  write_samples_csv(r, csv);
  std::istringstream lines(csv.str());
  std::string header, row;
  std::getline(lines, header);
  EXPECT_EQ(header.rfind("t,theta1,theta2,theta3,theta_dot1", 0), 0u) << header;
  const auto columns = std::count(header.begin(), header.end(), ',') + 1;
  // t, 4 per joint, x/ẋ/x_d, h, κ, κmax, one column per null-space term, ‖τ‖.
  EXPECT_EQ(columns, 1 + 4 * 3 + 6 + 3 + core::kTermCount + 1);
  for (const core::TermInfo& t : core::kTerms)
    EXPECT_NE(header.find("," + std::string(t.name) + "_added,"), std::string::npos) << header;
  int rows = 0;
  while (std::getline(lines, row)) {
    ++rows;
    EXPECT_EQ(std::count(row.begin(), row.end(), ',') + 1, columns) << row;
  }
  EXPECT_EQ(rows, r.samples_size());
}

TEST(Report, CsvWithTheArmAddsJointPositions) {
  const v1::Result r = paper_result(core::Preset::baseline);
  const core::ArmModel arm = core::ArmModel::paper();
  std::ostringstream csv;
  write_samples_csv(r, csv, &arm);
  std::istringstream lines(csv.str());
  std::string header, first;
  std::getline(lines, header);
  std::getline(lines, first);
  EXPECT_NE(header.find(",px0,py0,px1,py1,px2,py2,px3,py3"), std::string::npos) << header;
  // At θ0 the tip (px3, py3) is at (−1, 2): the last two columns.
  const auto last_comma = first.rfind(',');
  const auto before = first.rfind(',', last_comma - 1);
  EXPECT_NEAR(std::stod(first.substr(before + 1, last_comma - before - 1)), -1.0, 1e-12);
  EXPECT_NEAR(std::stod(first.substr(last_comma + 1)), 2.0, 1e-12);
}

// The samples CSV is machine-readable: the same bytes under a locale whose
// decimal point is ',' (and that groups thousands), '.' in every number.
TEST(Report, SamplesCsvIsTheSameUnderACommaLocale) {
  const core::Scenario s = core::paper_scenario(core::Preset::baseline);
  const v1::Result r = paper_result(core::Preset::baseline);
  std::ostringstream classic;
  write_samples_csv(r, classic, &s.arm);
  testing::CommaLocale comma;
  SCOPED_TRACE(comma.describe());
  std::ostringstream under_comma;
  write_samples_csv(r, under_comma, &s.arm);
  EXPECT_EQ(under_comma.str(), classic.str());
  // Every field of a data row is a plain number: no decimal comma crept in.
  std::istringstream lines(under_comma.str());
  std::string header, row;
  std::getline(lines, header);
  std::getline(lines, row);
  EXPECT_EQ(std::count(row.begin(), row.end(), ','), std::count(header.begin(), header.end(), ','));
}

}  // namespace
}  // namespace impactsim::client
