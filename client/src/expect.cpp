#include "expect.hpp"

#include <cctype>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ostream>
#include <tuple>

#include "impactsim/schema/document.hpp"
#include "impactsim/schema/numbers.hpp"

namespace impactsim::client {

using schema::format_fixed;
using schema::format_general;
using schema::parse_number;
using schema::parse_number_prefix;

namespace {

std::string fmt(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.6g", v);
  return buf;
}

std::string xml_escape(const std::string& s) {
  std::string out;
  for (char c : s) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      // XML 1.0 has no way to write the other control characters, not even
      // as a reference: each becomes U+FFFD.
      default:
        if (static_cast<unsigned char>(c) < 0x20 && c != '\t' && c != '\n' && c != '\r')
          out += "\xEF\xBF\xBD";
        else
          out += c;
    }
  }
  return out;
}

// The value of a numeric metric; nullopt if the summary has none (e.g. no impact).
std::optional<double> value(const std::string& metric, int index, const v1::Summary& s,
                            std::string& why) {
  const v1::ImpactEvent& ev = s.first_impact();
  if (metric == "impulse" || metric == "impact_time" || metric == "h_at_impact") {
    if (!s.has_first_impact()) {
      why = "there was no impact";
      return std::nullopt;
    }
    return metric == "impulse" ? ev.impulse() : metric == "impact_time" ? ev.time() : ev.h();
  }
  if (metric == "peak_torque") {
    if (index < 0 || index >= s.peak_abs_tau_size()) {
      why = "the arm has " + std::to_string(s.peak_abs_tau_size()) + " joints";
      return std::nullopt;
    }
    return s.peak_abs_tau(index);
  }
  // The jump metrics, per joint, over every impact.
  for (const auto& [name, field] : {std::pair{"velocity_jump", &s.peak_abs_delta_theta_dot()},
                                    std::pair{"post_impact_speed", &s.peak_abs_theta_dot_after()},
                                    std::pair{"joint_impulse", &s.peak_abs_joint_impulse()}}) {
    if (metric != name) continue;
    if (field->empty()) {
      why = "there was no impact";
      return std::nullopt;
    }
    if (index < 0 || index >= field->size()) {
      why = "the arm has " + std::to_string(field->size()) + " joints";
      return std::nullopt;
    }
    return field->Get(index);
  }
  if (metric == "impact_exceedances") return static_cast<double>(s.impact_limit_exceedances());
  if (metric == "floor_impulse" || metric == "floor_ratio") {
    if (!s.has_impulse_floor()) {
      why = "the planned path meets no wall within the arm's reach (no impulse floor)";
      return std::nullopt;
    }
    if (metric == "floor_impulse") return s.impulse_floor().impulse();
    if (!s.has_first_impact()) {
      why = "there was no impact";
      return std::nullopt;
    }
    return ev.impulse() / s.impulse_floor().impulse();
  }
  if (metric == "peak_torque_norm") return s.peak_tau_norm();
  if (metric == "norm_exceedances") return static_cast<double>(s.norm_limit_exceedances());
  if (metric == "joint_exceedances") return static_cast<double>(s.joint_limit_exceedances());
  if (metric == "exceedances")
    return static_cast<double>(std::max(s.norm_limit_exceedances(), s.joint_limit_exceedances()));
  if (metric == "max_tracking_error") return s.max_tracking_error();
  if (metric == "max_null_speed") return s.max_null_speed();
  if (metric == "steps") return static_cast<double>(s.steps());
  if (metric == "impact_count") return static_cast<double>(s.impact_count());
  if (metric == "end_time") return s.end_time();
  why = "unknown metric";
  return std::nullopt;
}

// Joint indices have at most this many digits (the arm check names the arm's
// joints after that; more digits would overflow the parse).
constexpr std::size_t kMaxIndexDigits = 6;

const char* const kKnownMetrics[] = {"impulse", "impact_time", "h_at_impact", "peak_torque",
                                     "peak_torque_norm", "exceedances", "norm_exceedances",
                                     "joint_exceedances", "max_tracking_error", "max_null_speed",
                                     "steps", "impact_count", "end_time", "end_reason", "velocity_jump",
                                     "post_impact_speed", "joint_impulse", "impact_exceedances", "floor_impulse",
                                     "floor_ratio"};

// Metrics with one value per joint: they take [i].
bool per_joint(const std::string& metric) {
  return metric == "peak_torque" || metric == "velocity_jump" || metric == "post_impact_speed" ||
         metric == "joint_impulse";
}

bool compare(double a, const std::string& op, double b) {
  if (op == "<") return a < b;
  if (op == "<=") return a <= b;
  if (op == ">") return a > b;
  if (op == ">=") return a >= b;
  if (op == "==") return a == b;
  return a != b;
}

}  // namespace

const char* expectation_metrics() {
  return "impulse, impact_time, h_at_impact, peak_torque[i], peak_torque_norm, exceedances, "
         "norm_exceedances, joint_exceedances, max_tracking_error, max_null_speed, steps, "
         "impact_count, end_time, velocity_jump[i], post_impact_speed[i], joint_impulse[i], "
         "impact_exceedances, floor_impulse, floor_ratio, end_reason (== or != a name); the right-hand side is a number "
         "or, with a reference result, a * ref.METRIC, ref.METRIC * a, ref.METRIC + b, ref.METRIC - b";
}

std::optional<Expectation> parse_expectation(const std::string& text, std::string& error) {
  Expectation e;
  e.text = text;
  std::size_t i = 0;
  auto skip = [&] {
    while (i < text.size() && std::isspace(static_cast<unsigned char>(text[i]))) ++i;
  };
  auto at = [&](const std::string& what) {
    error = "column " + std::to_string(i + 1) + ": " + what;
    return std::nullopt;
  };
  skip();
  const std::size_t name_start = i;
  while (i < text.size() && (std::isalnum(static_cast<unsigned char>(text[i])) || text[i] == '_')) ++i;
  e.metric = text.substr(name_start, i - name_start);
  if (e.metric.empty()) return at("expected a metric (" + std::string(expectation_metrics()) + ")");
  if (i < text.size() && text[i] == '[') {
    ++i;
    const std::size_t num_start = i;
    while (i < text.size() && std::isdigit(static_cast<unsigned char>(text[i]))) ++i;
    if (i == num_start || i >= text.size() || text[i] != ']') return at("expected a joint index and ']'");
    if (i - num_start > kMaxIndexDigits)
      return at("joint index " + text.substr(num_start, i - num_start) + " is over 999999");
    e.index = std::atoi(text.substr(num_start, i - num_start).c_str());
    ++i;
  }
  const bool indexed = per_joint(e.metric);
  if (indexed != (e.index >= 0))
    return at(indexed ? e.metric + " needs a joint index, e.g. " + e.metric + "[0]"
                      : e.metric + " takes no index");
  bool ok = false;
  for (const char* k : kKnownMetrics) ok = ok || e.metric == k;
  if (!ok) {
    i = name_start;
    return at("unknown metric '" + e.metric + "' (known: " + expectation_metrics() + ")");
  }
  skip();
  for (const char* op : {"<=", ">=", "==", "!=", "<", ">"}) {
    if (text.compare(i, std::string(op).size(), op) == 0) {
      e.op = op;
      i += e.op.size();
      break;
    }
  }
  if (e.op.empty()) return at("expected one of < <= > >= == != after '" + e.metric + "'");
  skip();
  if (e.metric == "end_reason") {
    if (e.op != "==" && e.op != "!=") return at("end_reason takes == or !=");
    const std::size_t w = i;
    while (i < text.size() && (std::isalnum(static_cast<unsigned char>(text[i])) || text[i] == '_')) ++i;
    e.word = text.substr(w, i - w);
    bool known_reason = false;
    for (int v = 1; v < v1::EndReason_descriptor()->value_count(); ++v)
      known_reason = known_reason ||
                     schema::enum_short_name(*v1::EndReason_descriptor()->value(v)) == e.word;
    if (!known_reason) {
      i = w;
      return at("expected an end reason (impact, duration, sustained_contact, cancelled, failed)");
    }
  } else {
    // scale * term + offset, term a number or ref.METRIC[i]:
    // [a *] term [* a] [(+|-) b].
    auto number_at = [&](double& v) {
      const std::size_t taken = parse_number_prefix(std::string_view(text).substr(i), v);
      if (taken == 0 || !std::isfinite(v)) return false;
      i += taken;
      return true;
    };
    auto take = [&](char c) {
      skip();
      if (i < text.size() && text[i] == c) {
        ++i;
        skip();
        return true;
      }
      return false;
    };
    auto reference_at = [&]() -> bool {
      if (text.compare(i, 4, "ref.") != 0) return false;
      i += 4;
      const std::size_t m = i;
      while (i < text.size() && (std::isalnum(static_cast<unsigned char>(text[i])) || text[i] == '_')) ++i;
      e.ref_metric = text.substr(m, i - m);
      e.uses_reference = true;
      return true;
    };
    if (reference_at()) {
    } else {
      if (!number_at(e.number)) return at("expected a number after '" + e.op + "' (or ref.METRIC)");
      if (take('*')) {
        e.scale = e.number;
        e.number = 0;
        if (!reference_at()) return at("expected ref.METRIC after '*'");
      }
    }
    if (e.uses_reference) {
      const std::size_t ref_start = i - e.ref_metric.size();
      if (i < text.size() && text[i] == '[') {
        ++i;
        const std::size_t num_start = i;
        while (i < text.size() && std::isdigit(static_cast<unsigned char>(text[i]))) ++i;
        if (i == num_start || i >= text.size() || text[i] != ']') return at("expected a joint index and ']'");
        if (i - num_start > kMaxIndexDigits)
          return at("joint index " + text.substr(num_start, i - num_start) + " is over 999999");
        e.ref_index = std::atoi(text.substr(num_start, i - num_start).c_str());
        ++i;
      }
      bool known_ref = false;
      for (const char* k : kKnownMetrics) known_ref = known_ref || e.ref_metric == k;
      if (!known_ref || e.ref_metric == "end_reason") {
        i = ref_start;
        return at("unknown metric 'ref." + e.ref_metric + "' (known: " + expectation_metrics() + ")");
      }
      if (per_joint(e.ref_metric) != (e.ref_index >= 0))
        return at(per_joint(e.ref_metric) ? "ref." + e.ref_metric + " needs a joint index"
                                          : "ref." + e.ref_metric + " takes no index");
      if (e.scale == 1 && take('*')) {
        if (!number_at(e.scale)) return at("expected a number after '*'");
      }
    }
    skip();
    if (i < text.size() && (text[i] == '+' || text[i] == '-')) {
      const bool minus = text[i] == '-';
      ++i;
      skip();
      if (!number_at(e.offset)) return at(std::string("expected a number after '") + (minus ? '-' : '+') + "'");
      if (minus) e.offset = -e.offset;
      if (!e.uses_reference) {
        e.number += e.offset;
        e.offset = 0;
      }
    }
  }
  skip();
  if (i != text.size()) return at("unexpected '" + text.substr(i) + "'");
  return e;
}

CheckResult check(const Expectation& e, const v1::Summary& s, const v1::Summary* reference) {
  CheckResult r;
  if (e.metric == "end_reason") {
    const std::string actual =
        schema::enum_short_name(*v1::EndReason_descriptor()->FindValueByNumber(s.end_reason()));
    r.passed = (actual == e.word) == (e.op == "==");
    if (!r.passed) r.message = e.text + ": end_reason = " + actual;
    return r;
  }
  std::string why;
  const std::optional<double> v = value(e.metric, e.index, s, why);
  const std::string name = e.metric + (e.index >= 0 ? "[" + std::to_string(e.index) + "]" : "");
  if (!v) {
    r.passed = false;
    r.message = e.text + ": " + why;
    return r;
  }
  double bound = e.number;
  std::string bound_text;
  if (e.uses_reference) {
    if (reference == nullptr) {
      r.passed = false;
      r.message = e.text + ": needs a reference result (--reference RESULT.json)";
      return r;
    }
    const std::optional<double> ref = value(e.ref_metric, e.ref_index, *reference, why);
    const std::string ref_name =
        "ref." + e.ref_metric + (e.ref_index >= 0 ? "[" + std::to_string(e.ref_index) + "]" : "");
    if (!ref) {
      r.passed = false;
      r.message = e.text + ": in the reference, " + why;
      return r;
    }
    bound = e.scale * *ref + e.offset;
    bound_text = ", " + ref_name + " = " + fmt(*ref) + ", bound " + fmt(bound);
  }
  r.passed = compare(*v, e.op, bound);
  if (!r.passed) r.message = e.text + ": " + name + " = " + fmt(*v) + bound_text;
  return r;
}

std::string joint_index_problem(const Expectation& e, int dof) {
  for (const auto& [metric, index, prefix] :
       {std::tuple<const std::string&, int, const char*>{e.metric, e.index, ""},
        std::tuple<const std::string&, int, const char*>{e.ref_metric, e.ref_index, "ref."}}) {
    if (index >= dof)
      return "expectation '" + e.text + "' names " + prefix + metric + "[" + std::to_string(index) +
             "], but the arm has " + std::to_string(dof) + " joints (0 to " + std::to_string(dof - 1) + ")";
  }
  return "";
}

const char* to_string(CaseError e) {
  switch (e) {
    case CaseError::none: return "";
    case CaseError::invalid: return "invalid";
    case CaseError::failed: return "failed";
    case CaseError::cancelled: return "cancelled";
    case CaseError::unavailable: return "unavailable";
    case CaseError::timeout: return "timeout";
    case CaseError::warning: return "warning";
  }
  return "";
}

std::string warning_name(v1::WarningCode code) {
  const auto* value = v1::WarningCode_descriptor()->FindValueByNumber(code);
  return value == nullptr ? std::to_string(static_cast<int>(code)) : schema::enum_short_name(*value);
}

void judge(CaseReport& c, const v1::Summary& s, const std::vector<Expectation>& expectations,
           const v1::Summary* reference, bool strict) {
  c.warnings.assign(s.warnings().begin(), s.warnings().end());
  if (s.end_reason() == v1::END_REASON_FAILED) {
    // A crash is never read as a controller regression: no expectation is checked.
    c.error = true;
    c.error_kind = CaseError::failed;
    c.error_message = "simulation failed: " + s.failure().message();
    return;
  }
  if (s.end_reason() == v1::END_REASON_CANCELLED) {
    // Nor is a partial run read as a whole one.
    c.error = true;
    c.error_kind = CaseError::cancelled;
    c.error_message = "the job was cancelled at t = " + fmt(s.end_time()) +
                      " s, before its run ended: its numbers are a partial run's";
    return;
  }
  for (const Expectation& e : expectations) c.checks.emplace_back(e, check(e, s, reference));
  if (strict && !c.warnings.empty()) {
    c.error = true;
    c.error_kind = CaseError::warning;
    std::string text;
    for (const v1::Warning& w : c.warnings)
      text += (text.empty() ? "" : "; ") + warning_name(w.code()) + ": " + w.message();
    c.error_message = "--strict: " + text;
  }
}

bool CaseReport::passed() const {
  if (error) return false;
  for (const auto& c : checks)
    if (!c.second.passed) return false;
  return true;
}

void write_junit(const std::string& suite_name, const std::vector<CaseReport>& cases, std::ostream& out) {
  int failures = 0, errors = 0;
  double total = 0;
  for (const CaseReport& c : cases) {
    if (c.error) ++errors;
    else if (!c.passed()) ++failures;
    total += c.seconds;
  }
  // The attributes' numbers as to_chars writes them: the same in any locale.
  const std::string counts = "tests=\"" + std::to_string(cases.size()) + "\" failures=\"" +
                             std::to_string(failures) + "\" errors=\"" + std::to_string(errors) +
                             "\" time=\"" + format_fixed(total, 3) + "\"";
  out << "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n";
  out << "<testsuites name=\"" << xml_escape(suite_name) << "\" " << counts << ">\n";
  out << "  <testsuite name=\"" << xml_escape(suite_name) << "\" " << counts << ">\n";
  for (const CaseReport& c : cases) {
    out << "    <testcase classname=\"" << xml_escape(c.suite) << "\" name=\"" << xml_escape(c.name)
        << "\" time=\"" << format_fixed(c.seconds, 3) << "\" assertions=\"" << std::to_string(c.checks.size())
        << "\">\n";
    if (!c.warnings.empty()) {
      out << "      <properties>\n";
      for (const v1::Warning& w : c.warnings)
        out << "        <property name=\"warning." << xml_escape(warning_name(w.code())) << "\" value=\""
            << xml_escape(w.message()) << "\"/>\n";
      out << "      </properties>\n";
    }
    if (c.error) {
      out << "      <error message=\"" << xml_escape(c.error_message) << "\"";
      if (c.error_kind != CaseError::none) out << " type=\"" << to_string(c.error_kind) << "\"";
      out << "/>\n";
    }
    for (const auto& [e, r] : c.checks) {
      if (!r.passed)
        out << "      <failure message=\"" << xml_escape(r.message) << "\" type=\"expectation\"/>\n";
    }
    std::string passed_text;
    for (const auto& [e, r] : c.checks)
      if (r.passed) passed_text += "passed: " + e.text + "\n";
    if (!passed_text.empty()) out << "      <system-out>" << xml_escape(passed_text) << "</system-out>\n";
    out << "    </testcase>\n";
  }
  out << "  </testsuite>\n</testsuites>\n";
}

}  // namespace impactsim::client
