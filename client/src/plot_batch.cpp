// The figures of a batch of runs (compare, sweep, Monte Carlo trials): the
// impulse and the peak torque against the first label, the impulse–peak-
// torque plane with its Pareto front, and for trials the distributions.
#include <algorithm>
#include <cmath>
#include <limits>
#include <map>

#include "plot.hpp"
#include "impactsim/schema/numbers.hpp"
#include "plot_script.hpp"
#include "report.hpp"

namespace impactsim::client {

using namespace plot_script;
using schema::parse_number;

namespace {

// A run's point on the plane: its largest peak |τ_i| before the first
// impact, and its impulse; false without an impact (or failed).
bool plane_point(const BatchRow& r, double& peak, double& impulse) {
  if (!r.valid || !ran_to_its_end(r.summary) || !r.summary.has_first_impact()) return false;
  peak = 0.0;
  for (double t : r.summary.peak_abs_tau()) peak = std::max(peak, std::abs(t));
  impulse = r.summary.first_impact().impulse();
  return std::isfinite(peak) && std::isfinite(impulse);
}

std::string labels_of(const BatchRow& r, const std::vector<std::string>& names) {
  std::string s;
  for (std::size_t l = 0; l < r.labels.size(); ++l)
    s += (s.empty() ? "" : ", ") +
         (names.size() > 1 && l < names.size() ? names[l].substr(names[l].rfind('.') + 1) + "=" : "") + r.labels[l];
  return s;
}

// The impulse–peak-torque plane: every run with an impact, the Pareto front
// (no other run has both less impulse and less peak torque) joined, its
// points labelled when there are few, and the impulse floor when every run
// shares one. With a controller.preset label, one front per preset.
Body plane_body(const std::vector<std::string>& label_names, const std::vector<BatchRow>& rows, ScriptStream& data,
                bool label_front) {
  int preset_label = -1;
  for (std::size_t l = 0; l < label_names.size(); ++l)
    if (label_names[l] == "controller.preset") preset_label = static_cast<int>(l);
  std::vector<std::string> groups;
  std::map<std::string, std::vector<std::pair<double, double>>> points;
  std::map<std::string, std::vector<const BatchRow*>> who;
  double floor = std::numeric_limits<double>::quiet_NaN();
  bool one_floor = true;
  std::size_t total = 0;
  for (const BatchRow& r : rows) {
    double peak = 0, impulse = 0;
    if (!plane_point(r, peak, impulse)) continue;
    const std::string group =
        preset_label >= 0 && static_cast<std::size_t>(preset_label) < r.labels.size() ? r.labels[preset_label] : "";
    if (!points.count(group)) groups.push_back(group);
    points[group].emplace_back(peak, impulse);
    who[group].push_back(&r);
    ++total;
    if (r.summary.has_impulse_floor()) {
      const double f = r.summary.impulse_floor().impulse();
      if (std::isnan(floor)) floor = f;
      one_floor = one_floor && std::abs(f - floor) <= 1e-9 * std::max(1.0, std::abs(floor));
    } else {
      one_floor = false;
    }
  }
  if (groups.empty()) groups.push_back("");
  // Peak torques over decades (an unbounded variant beside a bounded one):
  // a log axis keeps every front readable.
  double lo = std::numeric_limits<double>::infinity(), hi = 0;
  for (const auto& [group, pts] : points)
    for (const auto& [x, y] : pts)
      if (x > 0) lo = std::min(lo, x), hi = std::max(hi, x);
  const bool log_x = hi > 0 && hi / lo > 50;
  std::size_t on_fronts = 0;
  ScriptStream plot;
  for (std::size_t g = 0; g < groups.size(); ++g) {
    const auto& pts = points[groups[g]];
    const std::vector<std::size_t> front = pareto_front(pts);
    on_fronts += front.size();
    data << "$PLANE" << g << " << EOD\n";
    for (const auto& [x, y] : pts) data << num(x) << " " << num(y) << "\n";
    if (pts.empty()) data << "NaN NaN\n";
    data << "EOD\n$FRONT" << g << " << EOD\n";
    for (std::size_t i : front)
      data << num(pts[i].first) << " " << num(pts[i].second) << " " << quote(labels_of(*who[groups[g]][i], label_names))
           << "\n";
    if (front.empty()) data << "NaN NaN \"\"\n";
    data << "EOD\n";
    const std::string name = groups[g].empty() ? "" : " (" + groups[g] + ")";
    const char* c = groups.size() == 1 ? "#c0392b" : colour(g);
    plot << (g ? ", \\\n     " : "") << "$PLANE" << g << " using 1:2 with points pt 7 ps 0.6 lc rgb \""
         << (groups.size() == 1 ? "#9bb7d4" : c) << "\" title " << quote("runs" + name) << ", \\\n"
         << "     $FRONT" << g << " using 1:2 with linespoints lw 2 pt 7 ps 0.9 lc rgb \"" << c << "\" title "
         << quote("Pareto front" + name);
    if (label_front && front.size() <= 8)
      plot << ", \\\n     $FRONT" << g << " using 1:2:3 with labels left offset 0.6,0.4 font \",9\" notitle";
  }
  if (one_floor && std::isfinite(floor))
    plot << ", \\\n     " << num(floor) << " with lines dt 2 lw 1.5 lc rgb \"#8e44ad\" title "
         << quote("impulse floor " + short_num(floor) + " N·s");
  ScriptStream b;
  b << "set title " << quote("impulse against peak torque: " + std::to_string(total) + " runs, " +
                               std::to_string(on_fronts) + " on the Pareto front" +
                               (groups.size() > 1 ? "s (one per preset)" : "")) << "\n"
    << "set xlabel \"peak |τ_i| before the first impact [N·m]\"\nset ylabel \"impulse [N·s]\"\n"
    << "set yrange [0:*]\n" << (log_x ? "set logscale x\n" : "set xrange [0:*]\n")
    << "set key below left Left reverse\nplot " << plot.str() << "\n";
  return {"-plane", "impulse against peak torque with the Pareto front", b.str()};
}

// A histogram of `values`: about √n bins (5 to 40) over their range.
void histogram(const std::string& block, std::vector<double> values, ScriptStream& data, double& width) {
  data << "$" << block << " << EOD\n";
  width = 0;
  if (values.empty()) {
    data << "NaN NaN\nEOD\n";
    return;
  }
  std::sort(values.begin(), values.end());
  double lo = values.front(), hi = values.back();
  if (!(hi > lo)) {
    const double pad = std::max(1e-12, 0.005 * std::abs(lo));
    lo -= pad, hi += pad;
  }
  const int bins = std::clamp(static_cast<int>(std::lround(std::sqrt(static_cast<double>(values.size())))), 5, 40);
  width = (hi - lo) / bins;
  std::vector<int> count(static_cast<std::size_t>(bins), 0);
  for (double v : values) ++count[static_cast<std::size_t>(std::min(bins - 1, static_cast<int>((v - lo) / width)))];
  for (int i = 0; i < bins; ++i) data << num(lo + (i + 0.5) * width) << " " << count[static_cast<std::size_t>(i)] << "\n";
  data << "EOD\n";
}

}  // namespace

std::vector<std::size_t> pareto_front(const std::vector<std::pair<double, double>>& points) {
  std::vector<std::size_t> order(points.size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return points[a] < points[b]; });
  std::vector<std::size_t> front;
  double best = std::numeric_limits<double>::infinity();
  for (std::size_t i : order)
    if (points[i].second < best) {
      front.push_back(i);
      best = points[i].second;
    }
  return front;
}

std::string batch_plot_script(const std::vector<std::string>& label_names,
                              const std::vector<BatchRow>& rows, const std::string& stem,
                              const PlotStyle& style, std::vector<Figure>& figures) {
  if (!label_names.empty() && label_names[0] == "trial") return trials_plot_script(label_names, rows, stem, style, figures);
  const std::string x_name = label_names.empty() ? "run" : label_names[0];
  bool numeric = true;
  for (const BatchRow& r : rows) {
    double v;
    numeric = numeric && !r.labels.empty() && parse_finite(r.labels[0], v);
  }
  // Categories in order of appearance; series by the other labels.
  std::vector<std::string> categories, series_names;
  std::map<std::string, std::vector<const BatchRow*>> series;
  int dof = 0;
  double limit = std::numeric_limits<double>::quiet_NaN();
  for (const BatchRow& r : rows) {
    const std::string x = r.labels.empty() ? "" : r.labels[0];
    if (std::find(categories.begin(), categories.end(), x) == categories.end()) categories.push_back(x);
    std::string key;
    // "simulation.integrator" → "integrator": keys stay short.
    for (std::size_t l = 1; l < r.labels.size(); ++l)
      key += (key.empty() ? "" : ", ") + label_names[l].substr(label_names[l].rfind('.') + 1) + "=" + r.labels[l];
    if (!series.count(key)) series_names.push_back(key);
    series[key].push_back(&r);
    if (r.valid && ran_to_its_end(r.summary)) {
      dof = std::max(dof, r.summary.peak_abs_tau_size());
      if (!std::isfinite(limit) && r.summary.torque_limit_norm() > 0) limit = r.summary.torque_limit_norm();
    }
  }
  const double nan = std::numeric_limits<double>::quiet_NaN();
  ScriptStream data;
  for (std::size_t k = 0; k < series_names.size(); ++k) {
    std::vector<std::pair<double, const BatchRow*>> points;
    for (const BatchRow* r : series[series_names[k]]) {
      double x = 0;
      if (numeric) {
        parse_finite(r->labels[0], x);
      } else {
        x = static_cast<double>(std::find(categories.begin(), categories.end(), r->labels.empty() ? "" : r->labels[0]) -
                                categories.begin());
      }
      points.emplace_back(x, r);
    }
    std::stable_sort(points.begin(), points.end(),
                     [](const auto& a, const auto& b) { return a.first < b.first; });
    // x, impulse, peak ‖τ‖, peak |τ1..n|
    data << "$B" << k << " << EOD\n";
    for (const auto& [x, r] : points) {
      const bool ok = r->valid && ran_to_its_end(r->summary);
      const v1::Summary& s = r->summary;
      data << num(x) << " " << num(ok && s.has_first_impact() ? s.first_impact().impulse() : nan) << " "
           << num(ok ? s.peak_tau_norm() : nan);
      for (int i = 0; i < dof; ++i) data << " " << num(ok && i < s.peak_abs_tau_size() ? s.peak_abs_tau(i) : nan);
      data << "\n";
    }
    data << "EOD\n";
  }
  ScriptStream axis;
  axis << "set xlabel " << quote(x_name) << "\nset key below left Left reverse maxcols 2\n";
  if (style.log_x) {
    bool positive = numeric;
    for (const BatchRow& r : rows) {
      double v = 0;
      positive = positive && parse_number(r.labels[0], v) && v > 0;
    }
    if (positive) {
      axis << "set logscale x\n";
    } else {
      axis << "set label 3 " << quote("--log-x ignored: " + x_name + " has values that are not positive numbers")
           << " at graph 0.02, graph 0.96 left tc rgb \"#c0392b\"\n";
    }
  }
  if (!numeric) {
    axis << "set xrange [-0.5:" << num(categories.size() - 0.5) << "]\nset xtics (";
    for (std::size_t i = 0; i < categories.size(); ++i) axis << (i ? ", " : "") << quote(categories[i]) << " " << i;
    axis << ")\n";
  }
  const std::string how = numeric ? "with linespoints lw 2 pt 7 ps 0.8" : "with points pt 7 ps 1.4";
  auto series_title = [&](std::size_t k, const std::string& what) {
    return quote(series_names[k].empty() ? what : what + " (" + series_names[k] + ")");
  };

  std::vector<Body> bodies;
  {
    ScriptStream b;
    b << "set title " << quote("impulse at the first impact (eq. 27) against " + x_name) << "\n"
      << axis.str() << "set ylabel \"impulse [N·s]\"\nset yrange [0:*]\nplot ";
    for (std::size_t k = 0; k < series_names.size(); ++k)
      b << (k ? ", \\\n     " : "") << "$B" << k << " using 1:2 " << how << " lc rgb \"" << colour(k)
        << "\" title " << series_title(k, "impulse");
    b << "\n";
    bodies.push_back({"-impulse", "impulse against " + x_name, b.str()});
  }
  {
    ScriptStream b;
    b << "set title " << quote("peak torque before the first impact against " + x_name) << "\n"
      << axis.str() << "set ylabel \"peak torque [N·m]\"\nset yrange [0:*]\nplot ";
    int curves = 0;
    for (std::size_t k = 0; k < series_names.size(); ++k) {
      b << (curves++ ? ", \\\n     " : "") << "$B" << k << " using 1:3 " << how << " lc rgb \"" << colour(k)
        << "\" title " << series_title(k, "peak ‖τ‖");
      if (series_names.size() == 1)
        for (int i = 0; i < dof; ++i)
          b << ", \\\n     $B0 using 1:" << 4 + i << " " << how << " dt 2 lc rgb \"" << colour(i + 1)
            << "\" title " << quote("peak |τ" + std::to_string(i + 1) + "|");
    }
    if (std::isfinite(limit))
      b << ", \\\n     " << num(limit) << " with lines dt 3 lw 1.5 lc rgb \"#888888\" title "
        << quote("‖τL‖ = " + label_num(limit) + " N·m");
    b << "\n";
    bodies.push_back({"-peak-torque", "peak torque against " + x_name, b.str()});
  }
  bodies.push_back(plane_body(label_names, rows, data, true));
  return emit(data.str(), bodies, stem, style, figures,
              std::to_string(rows.size()) + " runs against " + x_name);
}

std::string trials_plot_script(const std::vector<std::string>& label_names, const std::vector<BatchRow>& rows,
                               const std::string& stem, const PlotStyle& style, std::vector<Figure>& figures) {
  std::vector<double> impulse, torque;
  for (const BatchRow& r : rows) {
    double peak = 0, f = 0;
    if (!plane_point(r, peak, f)) continue;
    impulse.push_back(f);
    torque.push_back(peak);
  }
  ScriptStream data;
  double w_impulse = 0, w_torque = 0;
  histogram("HI", impulse, data, w_impulse);
  histogram("HT", torque, data, w_torque);
  std::vector<Body> bodies;
  const std::string n = std::to_string(impulse.size()) + " of " + std::to_string(rows.size()) + " trials with an impact";
  for (const auto& [block, width, what, unit, suffix] :
       {std::tuple{"HI", w_impulse, "impulse at the first impact", "impulse [N·s]", "-impulse-histogram"},
        std::tuple{"HT", w_torque, "peak |τ_i| before the first impact", "peak torque [N·m]", "-peak-torque-histogram"}}) {
    ScriptStream b;
    b << "set title " << quote(std::string(what) + ": " + n) << "\n"
      << "set xlabel " << quote(unit) << "\nset ylabel \"trials\"\nset yrange [0:*]\n"
      << "set style fill solid 0.6 border lc rgb \"#1f4e79\"\nset boxwidth " << num(width > 0 ? width : 1) << "\n"
      << "plot $" << block << " using 1:2 with boxes lc rgb \"#1f77b4\" title \"trials per bin\"\n";
    bodies.push_back({suffix, std::string("distribution of the ") + what, b.str()});
  }
  bodies.push_back(plane_body(label_names, rows, data, false));
  return emit(data.str(), bodies, stem, style, figures, std::to_string(rows.size()) + " Monte Carlo trials");
}


}  // namespace impactsim::client
