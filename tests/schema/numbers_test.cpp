// Numbers for machine-readable output and input: the bytes printf writes in
// the "C" locale, and the same bytes (and parses) under a comma locale.
#include "impactsim/schema/numbers.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "support/comma_locale.hpp"

namespace impactsim::schema {
namespace {

std::string printf_g(double v, int precision) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*g", precision, v);
  return buf;
}

std::string printf_f(double v, int decimals) {
  char buf[400];
  std::snprintf(buf, sizeof buf, "%.*f", decimals, v);
  return buf;
}

// Values of every kind: small, large, subnormal, negative zero, integers,
// ones with few digits, and random bit patterns.
std::vector<double> samples() {
  std::vector<double> v = {0.0, -0.0, 1.0, -1.0, 0.1, 0.5, 1e-4, 1e-5, 123456.0, 1234567.0, 320.0,
                           135.35100000000001, 1e20, 1e-320, std::numeric_limits<double>::denorm_min(),
                           std::numeric_limits<double>::max(), std::numeric_limits<double>::lowest(),
                           std::numeric_limits<double>::infinity(), -std::numeric_limits<double>::infinity()};
  std::mt19937_64 bits(42);
  for (int i = 0; i < 20000; ++i) {
    double d;
    const std::uint64_t b = bits();
    std::memcpy(&d, &b, sizeof d);
    if (!std::isnan(d)) v.push_back(d);
    v.push_back(std::ldexp(static_cast<double>(bits() % 1000000), static_cast<int>(bits() % 80) - 40));
  }
  return v;
}

TEST(Numbers, GeneralIsPrintfsPercentGInTheCLocale) {
  for (double v : samples())
    for (int p : {1, 3, 6, 9, 15, 17}) ASSERT_EQ(format_general(v, p), printf_g(v, p)) << p;
  EXPECT_EQ(format_general(std::nan(""), 17), "nan");
  EXPECT_EQ(format_general(0.5, 17), "0.5");
  EXPECT_EQ(format_general(0.1, 17), "0.10000000000000001");
}

TEST(Numbers, FixedIsPrintfsPercentFInTheCLocale) {
  for (double v : samples())
    for (int d : {0, 1, 3, 6}) ASSERT_EQ(format_fixed(v, d), printf_f(v, d)) << d;
  EXPECT_EQ(format_fixed(0.0005, 3), "0.001");
}

TEST(Numbers, ParsesStrtodsDecimalSyntax) {
  double v = 0;
  EXPECT_TRUE(parse_number("0.0005", v));
  EXPECT_EQ(v, 0.0005);
  EXPECT_TRUE(parse_number("-1.5e3", v));
  EXPECT_EQ(v, -1500.0);
  EXPECT_TRUE(parse_number("+2", v));
  EXPECT_EQ(v, 2.0);
  EXPECT_TRUE(parse_number(".5", v));
  EXPECT_EQ(v, 0.5);
  EXPECT_TRUE(parse_number("inf", v));
  EXPECT_TRUE(std::isinf(v));
  EXPECT_TRUE(parse_number("nan", v));
  EXPECT_TRUE(std::isnan(v));
  for (const char* bad : {"", " 1", "1 ", "1,5", "+-1", "--1", "0x10", "1e400", "abc", "+"}) {
    v = 7;
    EXPECT_FALSE(parse_number(bad, v)) << bad;
    EXPECT_EQ(v, 7) << "left alone: " << bad;
  }
  EXPECT_EQ(parse_number_prefix("70 ", v), 2u);
  EXPECT_EQ(v, 70.0);
  EXPECT_EQ(parse_number_prefix("1,5", v), 1u);
  EXPECT_EQ(parse_number_prefix("x", v), 0u);
}

// A count or size on a command line: decimal digits alone, within 64 bits.
TEST(Numbers, AnUnsignedIsDigitsAloneWithin64Bits) {
  std::uint64_t v = 7;
  EXPECT_TRUE(parse_unsigned("0", v));
  EXPECT_EQ(v, 0u);
  EXPECT_TRUE(parse_unsigned("18446744073709551615", v));
  EXPECT_EQ(v, 18446744073709551615u);
  EXPECT_TRUE(parse_unsigned("000100000", v));
  EXPECT_EQ(v, 100000u);
  for (const char* bad : {"", "-1", "+1", " 1", "1 ", "1e3", "1.0", "0x10", "18446744073709551616",
                          "99999999999999999999999"}) {
    v = 7;
    EXPECT_FALSE(parse_unsigned(bad, v)) << bad;
    EXPECT_EQ(v, 7u) << bad << ": left as it was";
  }
}

TEST(Numbers, TheSameBytesAndValuesUnderACommaLocale) {
  const std::vector<double> values = samples();
  std::vector<std::string> general, fixed;
  for (double v : values) {
    general.push_back(format_general(v, 17));
    fixed.push_back(format_fixed(v, 3));
  }
  testing::CommaLocale comma;
  SCOPED_TRACE(comma.describe());
  if (comma.reaches() == testing::CommaLocale::Reach::c_library_and_iostreams) {
    // The locale is real: printf itself now writes commas.
    EXPECT_EQ(printf_f(0.5, 1), "0,5");
  }
  for (std::size_t i = 0; i < values.size(); ++i) {
    ASSERT_EQ(format_general(values[i], 17), general[i]);
    ASSERT_EQ(format_fixed(values[i], 3), fixed[i]);
  }
  double v = 0;
  EXPECT_TRUE(parse_number("0.0005", v));
  EXPECT_EQ(v, 0.0005);
  EXPECT_FALSE(parse_number("0,0005", v));
}

}  // namespace
}  // namespace impactsim::schema
