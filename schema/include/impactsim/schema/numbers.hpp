// Numbers in machine-readable output (CSV, JSON Lines, JUnit, gnuplot data)
// and input (--expect, sweep labels), always in the "C" locale's form ('.'
// as the decimal point, no digit grouping) whatever locale the process runs
// in: std::to_chars / std::from_chars, which never look at the locale.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

namespace impactsim::schema {

// printf("%.*g", precision, v) in the "C" locale: "0.001", "1e+20", "nan".
std::string format_general(double v, int precision);
// printf("%.*f", decimals, v) in the "C" locale.
std::string format_fixed(double v, int decimals);

// The number at the start of `text` (strtod's syntax in the "C" locale,
// without leading spaces and hexadecimal forms: "-1.5e3", "+2", "inf",
// "nan"); the characters it took, 0 if there is none or it is out of range.
std::size_t parse_number_prefix(std::string_view text, double& out);
// All of `text` is one such number.
bool parse_number(std::string_view text, double& out);
// All of `text` is a whole number 0..2^64 - 1 in decimal digits alone (no
// sign, no exponent): a count or size on a command line, which CLI11
// would wrap ("-1" as 2^64 - 1) or saturate.
bool parse_unsigned(std::string_view text, std::uint64_t& out);

}  // namespace impactsim::schema
