#include "impactsim/schema/numbers.hpp"

#include <charconv>
#include <system_error>

namespace impactsim::schema {

namespace {

// Enough for any double in %g with precision <= 17 and in %f of at most
// 17 decimals (DBL_MAX has 309 integer digits).
constexpr std::size_t kBuffer = 400;

std::string chars(double v, std::chars_format format, int precision) {
  char buf[kBuffer];
  const std::to_chars_result r = std::to_chars(buf, buf + sizeof buf, v, format, precision);
  return r.ec == std::errc() ? std::string(buf, r.ptr) : std::string();
}

}  // namespace

std::string format_general(double v, int precision) { return chars(v, std::chars_format::general, precision); }

std::string format_fixed(double v, int decimals) { return chars(v, std::chars_format::fixed, decimals); }

std::size_t parse_number_prefix(std::string_view text, double& out) {
  // from_chars takes no '+' (strtod does): a leading one is the sign of
  // what follows, never of a second sign.
  const bool plus = !text.empty() && text.front() == '+';
  const char* first = text.data() + (plus ? 1 : 0);
  const char* last = text.data() + text.size();
  if (plus && first != last && *first == '-') return 0;
  double v = 0;
  const std::from_chars_result r = std::from_chars(first, last, v, std::chars_format::general);
  if (r.ec != std::errc()) return 0;
  out = v;
  return static_cast<std::size_t>(r.ptr - text.data());
}

bool parse_number(std::string_view text, double& out) {
  double v = 0;
  if (text.empty() || parse_number_prefix(text, v) != text.size()) return false;
  out = v;
  return true;
}

bool parse_unsigned(std::string_view text, std::uint64_t& out) {
  if (text.empty() || text.find_first_not_of("0123456789") != std::string_view::npos) return false;
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), out);
  return ec == std::errc() && end == text.data() + text.size();
}

}  // namespace impactsim::schema
