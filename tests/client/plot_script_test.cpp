// The pieces of every figure's script: strings, numbers, and one body per
// format.
#include "plot_script.hpp"

#include <gtest/gtest.h>

#include <cmath>

#include "support/comma_locale.hpp"

namespace impactsim::client::plot_script {
namespace {

TEST(PlotScript, StringsAndNumbersAsGnuplotReadsThem) {
  EXPECT_EQ(quote("a \"b\" \\ c\nd"), "\"a \\\"b\\\" \\\\ c d\"");
  EXPECT_EQ(num(std::nan("")), "NaN");
  EXPECT_EQ(num(1234567.5), "1234567.5");
  EXPECT_EQ(short_num(0.07412), "0.0741");
  EXPECT_EQ(label_num(1732.0508), "1732.05");
  double v = 0;
  EXPECT_TRUE(parse_finite("2.5e3", v));
  EXPECT_EQ(v, 2500);
  EXPECT_FALSE(parse_finite("inf", v));
  EXPECT_FALSE(parse_finite("x", v));
  EXPECT_STRNE(colour(0), colour(1));
  EXPECT_STREQ(colour(0), colour(8));  // cycles
  testing::CommaLocale comma;
  EXPECT_EQ(num(1234567.5), "1234567.5");
  ScriptStream s;
  s << 1234567;
  EXPECT_EQ(s.str(), "1234567");
}

TEST(PlotScript, EveryBodyOncePerFormat) {
  PlotStyle style;
  style.formats = {"svg", "png"};
  std::vector<Figure> figures;
  const std::string script =
      emit("$D << EOD\n1 2\nEOD\n", {{"-a", "first", "plot $D\n"}, {"-b", "second", "plot $D\n"}}, "/tmp/s", style,
           figures, "heading");
  ASSERT_EQ(figures.size(), 4u);
  EXPECT_EQ(figures[0].path, "/tmp/s-a.svg");
  EXPECT_EQ(figures[3].path, "/tmp/s-b.png");
  EXPECT_EQ(figures[1].what, "second");
  EXPECT_EQ(script.find("# heading"), 0u);
  EXPECT_NE(script.find("set terminal pngcairo"), std::string::npos);
  EXPECT_NE(script.find("set output \"/tmp/s-b.png\""), std::string::npos);
}

}  // namespace
}  // namespace impactsim::client::plot_script
