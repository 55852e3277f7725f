#include "monte_carlo.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <ostream>

#include "report.hpp"

namespace impactsim::client {

bool plan_trials(const v1::Scenario& base, long long trials, std::uint64_t seed,
                 const std::vector<std::string>& perturb, schema::TrialPlan& plan, std::ostream& err) {
  std::vector<schema::Perturbation> perturbations;
  bool ok = true;
  for (const std::string& spec : perturb) {
    schema::Perturbation p;
    std::string error;
    if (!schema::parse_perturbation(spec, p, error)) {
      err << "error: --perturb " << error << "\n";
      ok = false;
    }
    perturbations.push_back(p);
  }
  if (!ok) return false;
  const std::vector<schema::Issue> issues = schema::random_trials(base, perturbations, trials, seed, plan);
  if (issues.empty()) return true;
  for (const schema::Issue& i : issues) {
    // perturb[k] names the k-th --perturb; "random" the trial count.
    const std::string where = i.path.rfind("perturb", 0) == 0 ? "--" + i.path
                              : i.path == "random"           ? std::string("--random")
                                                              : i.path;
    err << "error: " << where << ": " << i.message << "\n";
  }
  return false;
}

Quantiles quantiles(std::vector<double> values) {
  Quantiles q;
  q.count = static_cast<int>(values.size());
  if (values.empty()) return q;
  std::sort(values.begin(), values.end());
  auto rank = [&](double p) {
    const std::size_t k = static_cast<std::size_t>(std::ceil(p * static_cast<double>(values.size())));
    return values[std::max<std::size_t>(k, 1) - 1];
  };
  q.p5 = rank(0.05);
  q.p50 = rank(0.50);
  q.p95 = rank(0.95);
  q.max = values.back();
  double sum = 0.0;
  for (double v : values) sum += v;
  q.mean = sum / static_cast<double>(values.size());
  return q;
}

TrialStatistics trial_statistics(const std::vector<BatchRow>& rows) {
  TrialStatistics s;
  std::vector<double> impulse, ratio, torque, jump, speed, joint;
  auto largest = [](const google::protobuf::RepeatedField<double>& v) {
    double m = 0.0;
    for (double x : v) m = std::max(m, std::abs(x));
    return m;
  };
  for (const BatchRow& r : rows) {
    ++s.trials;
    if (!r.valid) continue;
    ++s.valid;
    const v1::Summary& m = r.summary;
    if (m.end_reason() == v1::END_REASON_FAILED) {
      ++s.failed;
      continue;
    }
    if (!ran_to_its_end(m)) {  // cancelled: a partial run is no trial's outcome
      ++s.cancelled;
      continue;
    }
    torque.push_back(largest(m.peak_abs_tau()));
    if (m.joint_limit_exceedances() > 0) ++s.torque_exceeded;
    if (m.impact_limit_exceedances() > 0) ++s.impact_bound_exceeded;
    if (m.warnings_size() > 0) ++s.warned;
    if (!m.has_first_impact()) continue;
    ++s.with_impact;
    impulse.push_back(m.first_impact().impulse());
    if (m.has_impulse_floor() && m.impulse_floor().impulse() > 0.0)
      ratio.push_back(m.first_impact().impulse() / m.impulse_floor().impulse());
    jump.push_back(largest(m.peak_abs_delta_theta_dot()));
    speed.push_back(largest(m.peak_abs_theta_dot_after()));
    joint.push_back(largest(m.peak_abs_joint_impulse()));
  }
  s.impulse = quantiles(impulse);
  s.floor_ratio = quantiles(ratio);
  s.peak_torque = quantiles(torque);
  s.velocity_jump = quantiles(jump);
  s.post_impact_speed = quantiles(speed);
  s.joint_impulse = quantiles(joint);
  return s;
}

namespace {

std::string num(double v, const char* f = "%.4g") {
  char buf[64];
  std::snprintf(buf, sizeof buf, f, v);
  return buf;
}

std::string share(int part, int whole) {
  return std::to_string(part) + "/" + std::to_string(whole) +
         (whole > 0 ? " (" + num(100.0 * part / whole, "%.1f") + " %)" : std::string());
}

}  // namespace

void print_trial_statistics(const TrialStatistics& s, std::ostream& out) {
  const int ran = s.valid - s.failed - s.cancelled;
  out << "trials            " << s.trials << " (" << s.valid << " valid, " << s.failed << " failed"
      << (s.cancelled > 0 ? ", " + std::to_string(s.cancelled) + " cancelled" : std::string()) << ")\n";
  out << "with an impact    " << share(s.with_impact, ran) << "\n";
  char head[128];
  std::snprintf(head, sizeof head, "%-28s %10s %10s %10s %10s %8s\n", "", "p5", "p50", "p95", "max", "spread");
  out << head;
  for (const auto& [name, q] : {std::pair<const char*, const Quantiles&>{"impulse [N*s]", s.impulse},
                                {"impulse / floor", s.floor_ratio},
                                {"peak |tau_i| [N*m]", s.peak_torque},
                                {"max |dtheta_dot_i| [rad/s]", s.velocity_jump},
                                {"max |theta_dot+_i| [rad/s]", s.post_impact_speed},
                                {"max |J^T n F|_i [N*m*s]", s.joint_impulse}}) {
    char line[160];
    if (q.count == 0) {
      std::snprintf(line, sizeof line, "%-28s %10s\n", name, "-");
    } else {
      std::snprintf(line, sizeof line, "%-28s %10.4g %10.4g %10.4g %10.4g %7.2f%%\n", name, q.p5, q.p50, q.p95, q.max,
                    100.0 * q.spread());
    }
    out << line;
  }
  out << "over a torque limit  " << share(s.torque_exceeded, ran) << " of the trials (some |tau_i| > tauL_i before the impact)\n";
  out << "over an impact bound " << share(s.impact_bound_exceeded, ran) << "\n";
  out << "with a warning       " << share(s.warned, ran) << "\n";
  out << "(spread = (p95 - p5) / p50; percentiles by nearest rank)\n";
}

}  // namespace impactsim::client
