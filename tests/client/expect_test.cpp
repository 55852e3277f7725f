#include "expect.hpp"

#include <gtest/gtest.h>

#include <sstream>

#include "support/comma_locale.hpp"

namespace impactsim::client {
namespace {

v1::Summary summary() {
  v1::Summary s;
  s.set_end_reason(v1::END_REASON_IMPACT);
  s.mutable_first_impact()->set_impulse(135.351);
  s.mutable_first_impact()->set_time(1.18);
  s.mutable_first_impact()->set_h(0.0344);
  for (double t : {204.5, 48.9, 14.7}) s.add_peak_abs_tau(t);
  s.set_norm_limit_exceedances(0);
  s.set_joint_limit_exceedances(2);
  s.set_steps(1184);
  for (double v : {0.9, 4.5, 16.5}) s.add_peak_abs_delta_theta_dot(v);
  for (double v : {4.2, 3.8, 18.7}) s.add_peak_abs_theta_dot_after(v);
  for (double v : {45.2, 22.6, 22.7}) s.add_peak_abs_joint_impulse(v);
  s.set_impact_limit_exceedances(1);
  s.mutable_impulse_floor()->set_impulse(13.5);
  return s;
}

bool holds(const std::string& text) {
  std::string error;
  auto e = parse_expectation(text, error);
  EXPECT_TRUE(e) << text << ": " << error;
  return e && check(*e, summary()).passed;
}

std::string malformed(const std::string& text) {
  std::string error;
  EXPECT_FALSE(parse_expectation(text, error)) << text;
  return error;
}

TEST(Expect, GoodExpressions) {
  EXPECT_TRUE(holds("impulse < 140"));
  EXPECT_FALSE(holds("impulse < 70"));
  EXPECT_TRUE(holds("impulse>=135.351"));
  EXPECT_TRUE(holds("  peak_torque[0] <= 400 "));
  EXPECT_FALSE(holds("peak_torque[2] > 20"));
  EXPECT_TRUE(holds("end_reason == impact"));
  EXPECT_TRUE(holds("end_reason != duration"));
  EXPECT_FALSE(holds("end_reason == failed"));
  EXPECT_TRUE(holds("norm_exceedances == 0"));
  EXPECT_FALSE(holds("exceedances == 0"));  // the larger of norm and joint counts
  EXPECT_TRUE(holds("steps != 0"));
  EXPECT_TRUE(holds("impact_time < 1.2e0"));
  EXPECT_TRUE(holds("h_at_impact > 0.03"));
  EXPECT_TRUE(holds("velocity_jump[2] < 17"));
  EXPECT_FALSE(holds("post_impact_speed[2] <= 18"));
  EXPECT_TRUE(holds("joint_impulse[0] > 45"));
  EXPECT_TRUE(holds("impact_exceedances == 1"));
  EXPECT_TRUE(holds("floor_impulse == 13.5"));
  EXPECT_TRUE(holds("floor_ratio > 10"));  // 135.351 / 13.5
  EXPECT_FALSE(holds("floor_ratio < 10"));
}

TEST(Expect, JumpAndFloorMetricsNeedWhatTheyRead) {
  std::string error;
  EXPECT_NE(malformed("joint_impulse < 3").find("joint_impulse needs a joint index"), std::string::npos);
  EXPECT_NE(malformed("floor_ratio[0] < 3").find("takes no index"), std::string::npos);
  EXPECT_NE(malformed("impulse < ref.velocity_jump").find("ref.velocity_jump needs a joint index"), std::string::npos);
  v1::Summary none = summary();
  none.clear_first_impact();
  none.clear_peak_abs_joint_impulse();
  none.clear_impulse_floor();
  for (const char* text : {"joint_impulse[0] < 50", "floor_impulse < 20", "floor_ratio < 2"}) {
    auto e = parse_expectation(text, error);
    ASSERT_TRUE(e) << error;
    const CheckResult c = check(*e, none);
    EXPECT_FALSE(c.passed) << text;
    EXPECT_TRUE(c.message.find("no impact") != std::string::npos ||
                c.message.find("no impulse floor") != std::string::npos)
        << c.message;
  }
  auto e = parse_expectation("joint_impulse[1] <= 1.0 * ref.joint_impulse[1]", error);
  ASSERT_TRUE(e) << error;
  const v1::Summary ref = summary();
  EXPECT_TRUE(check(*e, ref, &ref).passed);
}

TEST(Expect, MalformedExpressionsSayWhereTheyBreak) {
  EXPECT_NE(malformed("impulse <").find("column 10: expected a number after '<'"), std::string::npos);
  EXPECT_NE(malformed("impuls < 3").find("unknown metric 'impuls'"), std::string::npos);
  EXPECT_NE(malformed("impulse 3").find("expected one of < <= > >= == !="), std::string::npos);
  EXPECT_NE(malformed("peak_torque < 3").find("needs a joint index"), std::string::npos);
  EXPECT_NE(malformed("impulse[0] < 3").find("takes no index"), std::string::npos);
  EXPECT_NE(malformed("peak_torque[x] < 3").find("joint index"), std::string::npos);
  EXPECT_NE(malformed("impulse < 3 apples").find("unexpected 'apples'"), std::string::npos);
  EXPECT_NE(malformed("end_reason < impact").find("takes == or !="), std::string::npos);
  EXPECT_NE(malformed("").find("expected a metric"), std::string::npos);
  EXPECT_NE(malformed("impulse < nan").find("expected a number"), std::string::npos);
  EXPECT_NE(malformed("end_reason != faild").find("expected an end reason"), std::string::npos);
}

TEST(Expect, FailureMessagesNameTheActualValue) {
  std::string error;
  auto e = parse_expectation("impulse < 70", error);
  ASSERT_TRUE(e);
  const CheckResult r = check(*e, summary());
  EXPECT_FALSE(r.passed);
  EXPECT_EQ(r.message, "impulse < 70: impulse = 135.351");
  auto j = parse_expectation("peak_torque[5] < 1", error);
  ASSERT_TRUE(j);
  EXPECT_NE(check(*j, summary()).message.find("the arm has 3 joints"), std::string::npos);
  v1::Summary no_impact = summary();
  no_impact.clear_first_impact();
  EXPECT_NE(check(*e, no_impact).message.find("there was no impact"), std::string::npos);
}

TEST(Expect, ReferenceExpressionsReadTheReferenceSummary) {
  v1::Summary ref = summary();
  ref.mutable_first_impact()->set_impulse(133);
  ref.set_peak_abs_tau(0, 200);
  auto holds_against = [&](const std::string& text) {
    std::string error;
    auto e = parse_expectation(text, error);
    EXPECT_TRUE(e) << text << ": " << error;
    return e && check(*e, summary(), &ref).passed;
  };
  EXPECT_TRUE(holds_against("impulse <= 1.02 * ref.impulse"));   // 135.351 <= 135.66
  EXPECT_FALSE(holds_against("impulse <= 1.01 * ref.impulse"));  // 135.351 > 134.33
  EXPECT_TRUE(holds_against("impulse <= ref.impulse * 1.02"));
  EXPECT_TRUE(holds_against("peak_torque[0] <= ref.peak_torque[0] + 5"));
  EXPECT_FALSE(holds_against("peak_torque[0] <= ref.peak_torque[0] + 4"));
  EXPECT_TRUE(holds_against("impulse > ref.impulse - 1"));
  EXPECT_TRUE(holds_against("impulse < 140 - 1"));  // numbers only: plain arithmetic
  std::string error;
  const auto e = parse_expectation("impulse <= 1.01 * ref.impulse", error);
  ASSERT_TRUE(e);
  EXPECT_TRUE(e->uses_reference);
  const CheckResult r = check(*e, summary(), &ref);
  EXPECT_EQ(r.message, "impulse <= 1.01 * ref.impulse: impulse = 135.351, ref.impulse = 133, bound 134.33");
  EXPECT_NE(check(*e, summary(), nullptr).message.find("needs a reference"), std::string::npos);
}

TEST(Expect, MalformedReferenceExpressionsSayWhereTheyBreak) {
  EXPECT_NE(malformed("impulse < ref.bogus").find("unknown metric 'ref.bogus'"), std::string::npos);
  EXPECT_NE(malformed("impulse < 2 *").find("expected ref.METRIC after '*'"), std::string::npos);
  EXPECT_NE(malformed("impulse < ref.impulse +").find("expected a number after '+'"), std::string::npos);
  EXPECT_NE(malformed("impulse < ref.peak_torque").find("needs a joint index"), std::string::npos);
  EXPECT_NE(malformed("impulse < ref.impulse * ref.impulse").find("expected a number after '*'"),
            std::string::npos);
}

TEST(Expect, AJointTheArmLacksIsNamedWithTheJointCount) {
  std::string error;
  const auto e = parse_expectation("peak_torque[9] < 5", error);
  ASSERT_TRUE(e);
  EXPECT_EQ(joint_index_problem(*e, 3),
            "expectation 'peak_torque[9] < 5' names peak_torque[9], but the arm has 3 joints (0 to 2)");
  EXPECT_EQ(joint_index_problem(*e, 10), "");
  const auto r = parse_expectation("peak_torque[0] < ref.peak_torque[4]", error);
  ASSERT_TRUE(r);
  EXPECT_NE(joint_index_problem(*r, 3).find("ref.peak_torque[4]"), std::string::npos);
}

TEST(Expect, AFailedRunIsAnErrorAndItsExpectationsAreNotChecked) {
  std::string error;
  const std::vector<Expectation> es = {*parse_expectation("impulse < 5", error)};
  v1::Summary failed;
  failed.set_end_reason(v1::END_REASON_FAILED);
  failed.mutable_failure()->set_message("singular pose");
  CaseReport c;
  judge(c, failed, es, nullptr, false);
  EXPECT_TRUE(c.error);
  EXPECT_EQ(c.error_kind, CaseError::failed);
  EXPECT_TRUE(c.checks.empty());
  EXPECT_EQ(c.error_message, "simulation failed: singular pose");
}

// A cancelled job's summary is the part it ran: neither a pass nor a failed expectation.
TEST(Expect, ACancelledRunIsAnErrorAndItsExpectationsAreNotChecked) {
  std::string error;
  const std::vector<Expectation> es = {*parse_expectation("impact_count <= 1", error)};
  v1::Summary cancelled = summary();
  cancelled.set_end_reason(v1::END_REASON_CANCELLED);
  cancelled.set_end_time(0.25);
  CaseReport c;
  judge(c, cancelled, es, nullptr, false);
  EXPECT_TRUE(c.error);
  EXPECT_FALSE(c.passed());
  EXPECT_EQ(c.error_kind, CaseError::cancelled);
  EXPECT_TRUE(c.checks.empty());
  EXPECT_EQ(c.error_message, "the job was cancelled at t = 0.25 s, before its run ended: its numbers are a partial run's");
  c.name = "paced";
  std::ostringstream out;
  write_junit("s", {c}, out);
  EXPECT_NE(out.str().find("type=\"cancelled\""), std::string::npos) << out.str();
}

// Review: a suite or case name with a control character made XML that no
// parser reads (XML 1.0 cannot write them, not even as references).
TEST(Expect, JunitWritesNoControlCharacter) {
  CaseReport c;
  c.name = std::string("a\x1b" "b\x01<c>");
  std::ostringstream out;
  write_junit("s\x02x", {c}, out);
  const std::string xml = out.str();
  for (char ch : xml)
    EXPECT_FALSE(static_cast<unsigned char>(ch) < 0x20 && ch != '\n' && ch != '\t' && ch != '\r')
        << "control character " << static_cast<int>(ch) << " in\n" << xml;
  EXPECT_NE(xml.find("a\xEF\xBF\xBD" "b\xEF\xBF\xBD&lt;c&gt;"), std::string::npos) << xml;
}

TEST(Expect, JunitCarriesWarningsAsPropertiesAndTheErrorType) {
  v1::Summary s = summary();
  v1::Warning* w = s.add_warnings();
  w->set_code(v1::WARNING_CODE_TORQUE_LIMIT);
  w->set_message("some |tau_i| > tauL_i in 12 periods (joint 0 the worst) <before impact>");
  CaseReport plain, strict;
  judge(plain, s, {}, nullptr, false);
  judge(strict, s, {}, nullptr, true);
  plain.name = "plain";
  strict.name = "strict";
  EXPECT_FALSE(plain.error);
  EXPECT_EQ(strict.error_kind, CaseError::warning);
  std::ostringstream out;
  write_junit("w", {plain, strict}, out);
  const std::string xml = out.str();
  EXPECT_NE(xml.find("<property name=\"warning.torque_limit\" value=\"some |tau_i| &gt; tauL_i in 12 periods "
                     "(joint 0 the worst) &lt;before impact&gt;\"/>"),
            std::string::npos) << xml;
  EXPECT_NE(xml.find("failures=\"0\" errors=\"1\""), std::string::npos) << xml;
  EXPECT_NE(xml.find("type=\"warning\""), std::string::npos) << xml;
}

TEST(Expect, JunitHasATestCasePerRunAndItsFailures) {
  std::string error;
  const Expectation ok = *parse_expectation("impulse < 140", error);
  const Expectation bad = *parse_expectation("impulse < 70", error);
  CaseReport a{"suite", "a & b", 0.5, false, "", {{ok, check(ok, summary())}, {bad, check(bad, summary())}}, CaseError::none, {}};
  CaseReport b{"suite", "errored", 0.1, true, "no server at <x>", {}, CaseError::none, {}};
  std::ostringstream out;
  write_junit("paper", {a, b}, out);
  const std::string xml = out.str();
  EXPECT_EQ(xml.rfind("<?xml version=\"1.0\"", 0), 0u);
  EXPECT_NE(xml.find("<testsuites name=\"paper\" tests=\"2\" failures=\"1\" errors=\"1\""), std::string::npos) << xml;
  EXPECT_NE(xml.find("name=\"a &amp; b\""), std::string::npos);
  EXPECT_NE(xml.find("<failure message=\"impulse &lt; 70: impulse = 135.351\""), std::string::npos);
  EXPECT_NE(xml.find("<error message=\"no server at &lt;x&gt;\"/>"), std::string::npos);
  EXPECT_NE(xml.find("passed: impulse &lt; 140"), std::string::npos);
  // Well formed enough: every opened element is closed.
  for (const char* tag : {"testsuites", "testsuite", "testcase"}) {
    const std::string open = std::string("<") + tag + " ", close = std::string("</") + tag + ">";
    std::size_t opens = 0, closes = 0;
    for (std::size_t p = xml.find(open); p != std::string::npos; p = xml.find(open, p + 1)) ++opens;
    for (std::size_t p = xml.find(close); p != std::string::npos; p = xml.find(close, p + 1)) ++closes;
    EXPECT_EQ(opens, closes) << tag;
  }
}

TEST(Expect, NumbersAreReadAndWrittenWithAPointUnderACommaLocale) {
  std::string error;
  const Expectation bad = *parse_expectation("impulse < 70", error);
  CaseReport a{"suite", "a", 1234.5, false, "", {{bad, check(bad, summary())}}, CaseError::none, {}};
  std::ostringstream classic;
  write_junit("paper", {a}, classic);
  testing::CommaLocale comma;
  SCOPED_TRACE(comma.describe());
  auto e = parse_expectation("impulse < 135.5", error);
  ASSERT_TRUE(e) << error;
  EXPECT_EQ(e->number, 135.5);
  EXPECT_FALSE(parse_expectation("impulse < 135,5", error));
  std::ostringstream under_comma;
  write_junit("paper", {a}, under_comma);
  EXPECT_EQ(under_comma.str(), classic.str());
  EXPECT_NE(classic.str().find("time=\"1234.500\""), std::string::npos) << classic.str();
}

}  // namespace
}  // namespace impactsim::client
