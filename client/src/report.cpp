#include "report.hpp"

#include <cmath>
#include <cstdio>
#include <optional>
#include <sstream>
#include <vector>

#include "impactsim/schema/convert.hpp"
#include "impactsim/schema/document.hpp"
#include "impactsim/schema/numbers.hpp"

namespace impactsim::client {

using schema::format_fixed;
using schema::format_general;
using schema::parse_number;
using schema::parse_number_prefix;

namespace {

std::string num(double v, const char* fmt = "%.6g") {
  char buf[64];
  std::snprintf(buf, sizeof buf, fmt, v);
  return buf;
}

template <typename Repeated>
std::string list(const Repeated& values, const char* fmt = "%.6g") {
  std::string s = "[";
  for (int i = 0; i < static_cast<int>(values.size()); ++i) s += (i ? ", " : "") + num(values[i], fmt);
  return s + "]";
}

void row(std::ostringstream& out, const char* label, const std::string& value) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%-16s", label);
  out << buf << value << "\n";
}

// "warnings" and one line per warning (its code and complete message).
void warnings(std::ostringstream& out, const v1::Summary& s) {
  if (s.warnings_size() == 0) return;
  row(out, "warnings", std::to_string(s.warnings_size()));
  for (const v1::Warning& w : s.warnings()) {
    const auto* code = v1::WarningCode_descriptor()->FindValueByNumber(w.code());
    out << "  " << (code ? schema::enum_short_name(*code) : std::to_string(w.code())) << ": " << w.message() << "\n";
  }
}

}  // namespace

std::string format_summary(const v1::Summary& s) {
  std::ostringstream out;
  const std::string reason = schema::enum_short_name(*v1::EndReason_descriptor()->FindValueByNumber(s.end_reason()));
  row(out, "scenario", (s.scenario_name().empty() ? std::string("(unnamed)") : s.scenario_name()) +
                           " (" + std::to_string(s.dof()) + " joints" +
                           (s.redundant() ? ", redundant)" : ", NOT redundant)"));
  if (!s.note().empty()) row(out, "note", s.note());
  if (s.end_reason() == v1::END_REASON_FAILED) {
    row(out, "end", "FAILED: " + s.failure().message());
    warnings(out, s);
    return out.str();
  }
  row(out, "end", reason + " at t = " + num(s.end_time(), "%.6f") + " s after " +
                      std::to_string(s.steps()) + " control periods");
  if (s.has_first_impact()) {
    const v1::ImpactEvent& ev = s.first_impact();
    row(out, "first impact", "t = " + num(ev.time(), "%.9f") + " s on wall " +
                                 std::to_string(ev.wall()) + " at x = " + list(ev.x(), "%.6f") +
                                 " m, tip velocity " + list(ev.xdot(), "%.4f") + " m/s");
    row(out, "impulse", num(ev.impulse(), "%.3f") + " N*s (eq. 27)");
    row(out, "H at impact", num(ev.h(), "%.6f") + " 1/kg (effective mass " +
                                num(ev.effective_mass(), "%.3f") + " kg)");
    if (s.impact_count() > 1) row(out, "impacts", std::to_string(s.impact_count()));
  } else {
    row(out, "first impact", "none");
  }
  if (s.peak_abs_delta_theta_dot_size() > 0) {
    std::string jump = "max |dtheta_dot| " + list(s.peak_abs_delta_theta_dot(), "%.3f") + " rad/s, max |theta_dot+| " +
                       list(s.peak_abs_theta_dot_after(), "%.3f") + " rad/s, max |J^T n F| " +
                       list(s.peak_abs_joint_impulse(), "%.2f") + " N*m*s per joint";
    if (s.impact_limit_exceedances() > 0)
      jump += "; " + std::to_string(s.impact_limit_exceedances()) + " impact(s) over the arm's impact bounds";
    row(out, "impact jump", jump);
  }
  if (s.has_impulse_floor()) {
    const v1::ImpulseFloor& f = s.impulse_floor();
    std::vector<double> deg;
    for (double a : f.theta()) deg.push_back(a * 180.0 / 3.14159265358979323846);
    std::string text = num(f.impulse(), "%.3f") + " N*s at theta = " + list(deg, "%.2f") + " deg (H max " +
                       num(f.h_max(), "%.6f") + " 1/kg where the planned path meets wall " + std::to_string(f.wall()) +
                       "; " +
                       (f.certified() ? "global to a " + num(f.resolution() * 180.0 / 3.14159265358979323846, "%.2g") +
                                            " deg scan"
                                      : std::string("multistart local maximum, not certified")) +
                       (f.on_bound() ? "; on a bound: a joint touches a wall or its angle limit" : "") + ")";
    if (s.has_first_impact() && f.impulse() > 0.0)
      text += "; this run: " + num(s.first_impact().impulse() / f.impulse(), "%.3f") + " x the floor";
    row(out, "impulse floor", text);
  }
  row(out, "peak |tau|", list(s.peak_abs_tau(), "%.1f") + " N*m per joint, peak |tau| norm " +
                             num(s.peak_tau_norm(), "%.1f") + " N*m (before the first impact)");
  row(out, "torque limit", "|tauL| = " + num(s.torque_limit_norm(), "%.1f") +
                               " N*m; periods over it: " +
                               std::to_string(s.norm_limit_exceedances()) + " (norm), " +
                               std::to_string(s.joint_limit_exceedances()) + " (some joint)" +
                               (s.task_over_limit_periods() > 0
                                    ? "; the torque QP kept the limits over the task in " +
                                          std::to_string(s.task_over_limit_periods()) + " periods"
                                    : std::string()));
  row(out, "tracking", "max |x_d - x| = " + num(s.max_tracking_error(), "%.3g") + " m; max null-space speed " +
                           num(s.max_null_speed(), "%.3g") + " rad/s");
  std::string branches;
  for (const v1::BranchCount& b : s.branches())
    branches += (branches.empty() ? "" : ", ") + core::describe(b.terms()) + " " + std::to_string(b.periods());
  row(out, "terms added", (branches.empty() ? std::string("none") : branches) + " (control periods)");
  row(out, "kappa_max(t=0)",
      s.has_kappa_max_initial() ? num(s.kappa_max_initial(), "%.1f")
                                : std::string("no finite bound (grad H = 0 in the null space, or no admissible kappa)"));
  warnings(out, s);
  return out.str();
}

void write_samples_csv(const v1::Result& result, std::ostream& out, const core::ArmModel* arm) {
  const int n = result.summary().dof();
  out << "t";
  for (const char* name : {"theta", "theta_dot", "theta_ddot", "tau"})
    for (int i = 1; i <= n; ++i) out << "," << name << i;
  out << ",x,y,xdot,ydot,x_desired,y_desired,h,kappa,kappa_max";
  for (const core::TermInfo& t : core::kTerms) out << "," << t.name << "_added";
  out << ",tau_norm";
  const bool positions = arm != nullptr && arm->dof() == n;
  if (positions)
    for (int i = 0; i <= n; ++i) out << ",px" << i << ",py" << i;
  out << "\n";
  std::optional<core::ArmData> data;
  if (positions) data.emplace(*arm);
  // Every number as to_chars writes it: the same bytes in any locale.
  auto put = [&](double v) { out << "," << format_general(v, 17); };
  for (const v1::Sample& s : result.samples()) {
    out << format_general(s.t(), 17);
    for (const auto* field : {&s.theta(), &s.theta_dot(), &s.theta_ddot(), &s.tau()})
      for (double v : *field) put(v);
    for (const auto* field : {&s.x(), &s.xdot(), &s.x_desired()})
      for (double v : *field) put(v);
    put(s.h());
    put(s.kappa());
    if (s.has_kappa_max()) {
      put(s.kappa_max());
    } else {
      out << ",";
    }
    const core::TermSet terms = schema::term_set(s.terms_added());
    for (const core::TermInfo& t : core::kTerms) out << "," << (core::contains(terms, t.term) ? 1 : 0);
    put(s.tau_norm());
    if (positions) {
      core::JointVec theta(n);
      for (int i = 0; i < n; ++i) theta[i] = s.theta(i);
      core::kinematics(*arm, *data, theta);
      for (int i = 0; i <= n; ++i) {
        put(data->joints(0, i));
        put(data->joints(1, i));
      }
    }
    out << "\n";
  }
}

}  // namespace impactsim::client
