#include "plot.hpp"

#include <sys/wait.h>
#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <limits>
#include <locale>
#include <map>
#include <sstream>

#include "exit_codes.hpp"
#include "impactsim/core/arm.hpp"
#include "impactsim/schema/convert.hpp"
#include "impactsim/schema/document.hpp"
#include "impactsim/schema/numbers.hpp"
#include "plot_script.hpp"
#include "text_out.hpp"

namespace impactsim::client {

using schema::format_fixed;
using schema::format_general;
using schema::parse_number;
using schema::parse_number_prefix;

namespace fs = std::filesystem;
using namespace plot_script;

namespace {

// At most this many rows of a run go into the time plots (every k-th and
// the last): enough for a smooth SVG, small enough for a browser.
constexpr int kMaxPlotRows = 5000;
// About this many arm poses in the stick diagram.
constexpr int kPoses = 16;

// A POSIX shell single-quoted word.
std::string shell_quote(const std::string& s) {
  std::string q = "'";
  for (char c : s) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

// Every k-th row and the last, at most kMaxPlotRows.
std::vector<int> thin_rows(int n) {
  std::vector<int> rows;
  const int every = std::max(1, (n + kMaxPlotRows - 1) / kMaxPlotRows);
  for (int i = 0; i < n; i += every) rows.push_back(i);
  if (n > 0 && rows.back() != n - 1) rows.push_back(n - 1);
  return rows;
}

double value_or_nan(const google::protobuf::RepeatedField<double>& v, int i) {
  return i < v.size() ? v[i] : std::numeric_limits<double>::quiet_NaN();
}

// Joint positions p0 … pn of one pose, one "x y" line each, then a blank line.
void pose(const core::ArmModel& arm, core::ArmData& data,
          const google::protobuf::RepeatedField<double>& theta, std::ostringstream& out,
          double box[4]) {
  core::JointVec q = core::JointVec::Zero(arm.dof());
  for (int i = 0; i < arm.dof(); ++i) q[i] = value_or_nan(theta, i);
  core::kinematics(arm, data, q);
  for (int i = 0; i <= arm.dof(); ++i) {
    const double x = data.joints(0, i), y = data.joints(1, i);
    out << num(x) << " " << num(y) << "\n";
    if (std::isfinite(x) && std::isfinite(y)) {
      box[0] = std::min(box[0], x), box[1] = std::max(box[1], x);
      box[2] = std::min(box[2], y), box[3] = std::max(box[3], y);
    }
  }
  out << "\n";
}

std::string sanitize(const std::string& name) { return sanitize_stem(name); }

// Above this many times the largest τL, the torque figure is clipped.
constexpr double kOffScaleFactor = 10;
// The clipped range: ± this many times the largest τL.
constexpr double kClippedRange = 3;

std::string squashed(const std::string& s) {
  std::string out;
  for (char c : s)
    if (std::isalnum(static_cast<unsigned char>(c))) out += static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return out;
}

}  // namespace

std::string sanitize_stem(const std::string& name) {
  std::string s;
  for (char c : name) {
    const bool keep = std::isalnum(static_cast<unsigned char>(c)) || c == '_';
    if (keep) {
      s += c;
    } else if (!s.empty() && s.back() != '-') {
      s += '-';
    }
  }
  while (!s.empty() && s.back() == '-') s.pop_back();
  return s.empty() ? "run" : s;
}

std::string variant_name(const v1::Result& result) {
  const std::string name = result.summary().scenario_name().empty() ? "run" : result.summary().scenario_name();
  if (!result.has_scenario()) return name;
  const v1::Preset preset = result.scenario().controller().preset();
  const auto* value = v1::Preset_descriptor()->FindValueByNumber(preset == v1::PRESET_UNSPECIFIED ? v1::PRESET_PROPOSED : preset);
  if (value == nullptr) return name;
  const std::string preset_name = schema::enum_short_name(*value);
  if (squashed(name).find(squashed(preset_name)) != std::string::npos) return name;
  return name + " (" + preset_name + ")";
}

std::string run_plot_script(const v1::Result& result, const core::Scenario* scenario,
                            const std::string& stem, const PlotStyle& style,
                            std::vector<Figure>& figures, const std::string& title) {
  const v1::Summary& sum = result.summary();
  const int n = sum.dof() > 0 ? sum.dof()
                              : (result.samples_size() > 0 ? result.samples(0).theta_size() : 0);
  const std::string name = title.empty() ? variant_name(result) : title;
  const int rows = result.samples_size();
  const std::vector<int> picked = thin_rows(rows);

  // $S: t, τ1..n, H, ‖τ‖, x, y, x_d, y_d, then 0/1 per null-space term (list order).
  ScriptStream data;
  data << "$S << EOD\n";
  for (int r : picked) {
    const v1::Sample& s = result.samples(r);
    data << num(s.t());
    for (int i = 0; i < n; ++i) data << " " << num(value_or_nan(s.tau(), i));
    data << " " << num(s.h()) << " " << num(s.tau_norm());
    for (const auto* v : {&s.x(), &s.x_desired()})
      data << " " << num(value_or_nan(*v, 0)) << " " << num(value_or_nan(*v, 1));
    const core::TermSet terms = schema::term_set(s.terms_added());
    for (const core::TermInfo& t : core::kTerms) data << " " << (core::contains(terms, t.term) ? 1 : 0);
    data << "\n";
  }
  data << "EOD\n";
  const int c_h = 2 + n, c_x = 4 + n, c_xd = 6 + n, c_terms = 8 + n;
  const bool impact = sum.has_first_impact();
  const double t_impact = impact ? sum.first_impact().time() : 0.0;
  auto impact_marker = [&](std::ostringstream& b) {
    if (!impact) return;
    b << "set arrow 1 from " << num(t_impact) << ", graph 0 to " << num(t_impact)
      << ", graph 1 nohead dt 3 lw 1 lc rgb \"#c0392b\"\n"
      << "set label 1 \"impact\" at " << num(t_impact) << ", graph 0.96 right offset -0.5,0 tc rgb \"#c0392b\"\n";
  };

  std::vector<Body> bodies;
  const bool arm_ok = scenario != nullptr && scenario->arm.dof() == n && rows > 0;
  if (arm_ok) {
    core::ArmData arm_data(scenario->arm);
    double box[4] = {1e300, -1e300, 1e300, -1e300};
    ScriptStream poses, last;
    const int every = std::max(1, rows / kPoses);
    for (int r = 0; r < rows; r += every) pose(scenario->arm, arm_data, result.samples(r).theta(), poses, box);
    pose(scenario->arm, arm_data, impact ? sum.first_impact().theta() : result.samples(rows - 1).theta(), last,
         box);
    // The floor pose (the pose of least impulse at the planned contact).
    ScriptStream floor_pose;
    const bool floor = sum.has_impulse_floor() && sum.impulse_floor().theta_size() == n;
    if (floor) pose(scenario->arm, arm_data, sum.impulse_floor().theta(), floor_pose, box);
    for (int r : picked)
      for (const auto* v : {&result.samples(r).x(), &result.samples(r).x_desired()}) {
        const double x = value_or_nan(*v, 0), y = value_or_nan(*v, 1);
        if (!std::isfinite(x) || !std::isfinite(y)) continue;
        box[0] = std::min(box[0], x), box[1] = std::max(box[1], x);
        box[2] = std::min(box[2], y), box[3] = std::max(box[3], y);
      }
    const double span = std::max({box[1] - box[0], box[3] - box[2], 0.5});
    // Walls: a long segment along each wall through its point, clipped by the view.
    ScriptStream walls;
    for (const core::Wall& w : scenario->walls) {
      const double tx = -w.normal.y(), ty = w.normal.x(), L = 4.0 * span + 10.0;
      walls << num(w.point.x() - L * tx) << " " << num(w.point.y() - L * ty) << "\n"
            << num(w.point.x() + L * tx) << " " << num(w.point.y() + L * ty) << "\n\n";
      // The view includes each wall's point.
      box[0] = std::min(box[0], w.point.x()), box[1] = std::max(box[1], w.point.x());
      box[2] = std::min(box[2], w.point.y()), box[3] = std::max(box[3], w.point.y());
    }
    const double margin = 0.12 * std::max({box[1] - box[0], box[3] - box[2], 0.5});
    data << "$POSES << EOD\n" << poses.str() << "EOD\n$LAST << EOD\n" << last.str() << "EOD\n";
    if (!scenario->walls.empty()) data << "$WALLS << EOD\n" << walls.str() << "EOD\n";
    if (floor) data << "$FLOOR << EOD\n" << floor_pose.str() << "EOD\n";
    ScriptStream b;
    const double dt_pose = rows > 1 ? (result.samples(rows - 1).t() - result.samples(0).t()) * every / (rows - 1) : 0;
    b << "set title " << quote(name + ": arm motion, tip path and the " + (impact ? "pose at impact" : "final pose")) << "\n"
      << "set xlabel \"x [m]\"\nset ylabel \"y [m]\"\nset size ratio -1\n"
      << "set xrange [" << num(box[0] - margin) << ":" << num(box[1] + margin) << "]\n"
      << "set yrange [" << num(box[2] - margin) << ":" << num(box[3] + margin) << "]\n"
      << "plot ";
    if (!scenario->walls.empty()) b << "$WALLS using 1:2 with lines lw 4 lc rgb \"#555555\" title \"wall\", \\\n     ";
    b << "$POSES using 1:2 with linespoints lw 1 pt 7 ps 0.5 lc rgb \"#9bb7d4\" title "
      << quote("arm every " + short_num(dt_pose) + " s") << ", \\\n"
      << "     $S using " << c_xd << ":" << c_xd + 1 << " with lines dt 2 lw 1.5 lc rgb \"#e67e22\" title \"planned path\", \\\n"
      << "     $S using " << c_x << ":" << c_x + 1 << " with lines lw 2 lc rgb \"#27ae60\" title \"tip path\", \\\n"
      << "     $LAST using 1:2 with linespoints lw 3 pt 7 ps 0.9 lc rgb \"#c0392b\" title "
      << quote(impact ? "pose at impact" : "final pose");
    if (floor)
      b << ", \\\n     $FLOOR using 1:2 with linespoints dt 3 lw 2 pt 6 ps 0.9 lc rgb \"#8e44ad\" title "
        << quote("floor pose (" + short_num(sum.impulse_floor().impulse()) + " N·s)");
    b << "\n";
    bodies.push_back({"-arm", "arm motion (stick diagram), walls, the impact pose and the floor pose", b.str()});
  }

  {
    ScriptStream b;
    b << "set title " << quote(name + ": joint torques and the limits ±τL") << "\n"
      << "set xlabel \"t [s]\"\nset ylabel \"τ [N·m]\"\nset offsets 0, 0, graph 0.05, graph 0.05\n";
    impact_marker(b);
    std::vector<double> limits(static_cast<std::size_t>(n), std::numeric_limits<double>::quiet_NaN());
    for (int i = 0; i < n && scenario; ++i)
      limits[i] = scenario->controller.torque_limit.size() == n ? scenario->controller.torque_limit[i]
                                                                : core::kDefaultTorqueLimit;
    // Peaks far above τL would squash ±τL onto the axis: clip the range to
    // a few times τL and say how far off scale the peak is.
    double largest_limit = 0, peak = 0, peak_time = 0;
    int peak_joint = 0;
    for (double l : limits)
      if (std::isfinite(l)) largest_limit = std::max(largest_limit, l);
    for (int r : picked)
      for (int i = 0; i < n; ++i) {
        const double v = std::abs(value_or_nan(result.samples(r).tau(), i));
        if (std::isfinite(v) && v > peak) peak = v, peak_time = result.samples(r).t(), peak_joint = i;
      }
    if (largest_limit > 0 && peak > kOffScaleFactor * largest_limit) {
      const double range = kClippedRange * largest_limit;
      b << "set yrange [" << num(-range) << ":" << num(range) << "]\nset offsets 0, 0, 0, 0\n"
        << "set label 2 " << quote("off scale: peak |τ" + std::to_string(peak_joint + 1) + "| = " + label_num(peak) +
                                   " N·m at t = " + short_num(peak_time) + " s (" + short_num(peak / largest_limit) +
                                   "× τL; y clipped to ±" + label_num(kClippedRange) + " τL)")
        << " at graph 0.02, graph 0.04 left tc rgb \"#c0392b\" front\n";
    }
    b << "plot ";
    // One pair of lines when every joint has the same limit.
    const bool same = n > 0 && std::all_of(limits.begin(), limits.end(), [&](double l) { return l == limits[0]; });
    for (int i = 0; i < n; ++i) {
      const double limit = same && i > 0 ? std::numeric_limits<double>::quiet_NaN() : limits[i];
      b << (i ? ", \\\n     " : "") << "$S using 1:" << 2 + i << " with lines lw 2 lc rgb \"" << colour(i)
        << "\" title " << quote("τ" + std::to_string(i + 1));
      if (same && std::isfinite(limit))
        b << ", \\\n     " << num(limit) << " with lines dt 2 lw 1.5 lc rgb \"#888888\" title "
          << quote("±τL = " + label_num(limit) + " N·m") << ", \\\n     " << num(-limit)
          << " with lines dt 2 lw 1.5 lc rgb \"#888888\" notitle";
      else if (std::isfinite(limit))
        b << ", \\\n     " << num(limit) << " with lines dt 2 lw 1 lc rgb \"" << colour(i) << "\" title "
          << quote("±τL" + std::to_string(i + 1) + " = " + label_num(limit) + " N·m") << ", \\\n     "
          << num(-limit) << " with lines dt 2 lw 1 lc rgb \"" << colour(i) << "\" notitle";
    }
    if (n == 0) b << "NaN notitle";
    b << "\n";
    bodies.push_back({"-torque", "joint torques with the torque limits", b.str()});
  }

  {
    ScriptStream b;
    b << "set multiplot title " << quote(name + ": H(t) and the null-space terms added") << "\n"
      << "set lmargin 14\nset rmargin 30\n"
      << "set origin 0,0.34\nset size 1,0.62\nset format x \"\"\nset ylabel \"H [1/kg]\"\n";
    impact_marker(b);
    b << "plot $S using 1:" << c_h << " with lines lw 2 lc rgb \"#2c3e50\" title \"H = nᵀJM⁻¹Jᵀn\"\n"
      << "unset label 1\nset origin 0,0\nset size 1,0.36\nset format x \"% g\"\nset xlabel \"t [s]\"\n"
      << "set ylabel \"terms\"\nset yrange [-0.2:" << num(core::kTermCount + 0.2) << "]\nset ytics (";
    // One lane per term of the list: a band at height i..i+1 while it is added.
    static const char* const kLaneColours[] = {"#2980b9", "#c0392b", "#27ae60", "#8e44ad", "#d35400", "#16a085"};
    for (int i = 0; i < core::kTermCount; ++i)
      b << (i ? ", " : "") << quote(std::string(core::kTerms[static_cast<std::size_t>(i)].name)) << " " << num(i + 0.5);
    b << ")\nplot ";
    for (int i = 0; i < core::kTermCount; ++i) {
      const core::TermInfo& t = core::kTerms[static_cast<std::size_t>(i)];
      b << (i ? ", \\\n     " : "") << "$S using 1:(" << num(i + 0.1) << "+0.8*column(" << c_terms + i
        << ")) with steps lw 2 lc rgb \"" << kLaneColours[i % 6] << "\" title "
        << quote(std::string(t.symbol) + " " + std::string(t.name) + " term added");
    }
    b << "\n"
      << "unset multiplot\n";
    bodies.push_back({"-h", "H(t) with the timeline of the added null-space terms", b.str()});
  }
  return emit(data.str(), bodies, stem, style, figures, name + ": " + std::to_string(rows) + " samples");
}

bool render(const std::string& script, const std::string& script_path, const PlotStyle& style,
            std::string& error) {
  {
    std::ofstream f(script_path);
    if (!(f << script)) {
      error = "cannot write " + script_path + ": " + std::strerror(errno);
      return false;
    }
  }
  const std::string command = shell_quote(style.gnuplot) + " " + shell_quote(script_path) + " 2>&1";
  FILE* p = ::popen(command.c_str(), "r");
  if (!p) {
    error = "cannot run " + style.gnuplot + ": " + std::strerror(errno);
    return false;
  }
  std::string output;
  char buf[512];
  while (std::fgets(buf, sizeof buf, p)) output += buf;
  const int status = ::pclose(p);
  if (status == -1 || !WIFEXITED(status) || WEXITSTATUS(status) != 0) {
    const int code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    if (code == 127) {
      error = "cannot run '" + style.gnuplot +
              "': not found. impactctl plot draws with gnuplot: install gnuplot-nox "
              "(bash scripts/install-deps.sh) or point --gnuplot / IMPACTCTL_GNUPLOT at it";
    } else {
      error = style.gnuplot + " failed on " + script_path + " (exit " + std::to_string(code) + "): " + output;
    }
    return false;
  }
  return true;
}

bool parse_batch_json(const std::string& text, std::vector<std::string>& label_names,
                      std::vector<BatchRow>& rows, std::string& error) {
  YAML::Node root;
  try {
    root = YAML::Load(text);
  } catch (const YAML::Exception& e) {
    error = std::string("not valid JSON: ") + e.what();
    return false;
  }
  if (!root.IsSequence() || root.size() == 0) {
    error = "expected a non-empty JSON array of rows (impactctl sweep/compare --json)";
    return false;
  }
  for (std::size_t i = 0; i < root.size(); ++i) {
    const YAML::Node& r = root[i];
    const std::string where = "[" + std::to_string(i) + "]";
    if (!r.IsMap()) {
      error = where + ": expected an object with labels and a summary";
      return false;
    }
    BatchRow row;
    std::vector<std::string> names;
    for (const auto& kv : r) {
      const std::string key = kv.first.as<std::string>();
      if (key == "summary") {
        const auto issues = schema::parse_node(kv.second, row.summary);
        if (!issues.empty()) {
          error = where + ".summary: " + schema::format_issues(issues);
          return false;
        }
        row.valid = true;
      } else if (key == "error") {
        row.error = kv.second.IsScalar() ? kv.second.as<std::string>() : "";
      } else if (key == "share_of_reduction") {
        // A result compare/sweep --json writes beside the labels (only for a
        // row that has one), not a label: the figures work it out as
        // compare --plot does.
        continue;
      } else if (kv.second.IsScalar()) {
        names.push_back(key);
        row.labels.push_back(kv.second.as<std::string>());
      } else {
        error = where + "." + key + ": a label must be a string";
        return false;
      }
    }
    if (i == 0) {
      label_names = names;
    } else if (names != label_names) {
      error = where + ": its labels differ from the first row's";
      return false;
    }
    rows.push_back(std::move(row));
  }
  return true;
}

int local_run_result(const v1::Scenario& proto, v1::Result& result, std::ostream& err) {
  core::Scenario scenario;
  const auto issues = schema::to_core(proto, scenario);
  if (!issues.empty()) {
    err << "error: the scenario is invalid:\n" << schema::format_issues(issues);
    return kExitInvalidInput;
  }
  schema::to_proto(core::simulate(scenario), scenario.name, result, true);
  // As loaded, the overrides applied: as a server keeps it (review: with
  // every default written out, a field derived from another, a link's com
  // from its length, no longer followed a later --set of it).
  *result.mutable_scenario() = proto;
  return kExitOk;
}

namespace {

// `flag`: the option that named the folder (-o, --plot).
bool prepare_dir(const std::string& dir, std::ostream& err, const char* flag = "-o") {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec || !fs::is_directory(dir)) {
    err << "error: " << flag << " " << dir
        << ": cannot create the directory: " << (ec ? ec.message() : "not a directory") << "\n";
    return false;
  }
  return true;
}

int draw(const std::string& script, const std::string& stem, const PlotStyle& style,
         const std::vector<Figure>& figures, bool json, std::ostream& out, std::ostream& err) {
  std::string error;
  const std::string script_path = stem + ".gp";
  if (!render(script, script_path, style, error)) {
    err << "error: " << error << "\n";
    return kExitInvalidInput;
  }
  if (json) {
    out << "{\"script\": " << json_string(script_path) << ", \"figures\": [";
    for (std::size_t i = 0; i < figures.size(); ++i)
      out << (i ? ", " : "") << "{\"path\": " << json_string(figures[i].path)
          << ", \"what\": " << json_string(figures[i].what) << "}";
    out << "]}\n";
  } else {
    for (const Figure& f : figures) out << "wrote " << f.path << "  (" << f.what << ")\n";
    out << "gnuplot script " << script_path << "\n";
  }
  return kExitOk;
}

}  // namespace

int write_batch_plots(const std::string& dir, const std::string& stem, const PlotStyle& style,
                      const std::vector<std::string>& label_names,
                      const std::vector<BatchRow>& rows, std::ostream& err) {
  if (!prepare_dir(dir, err, "--plot")) return kExitInvalidInput;
  std::vector<Figure> figures;
  const std::string path = (fs::path(dir) / sanitize(stem)).string();
  const std::string script = batch_plot_script(label_names, rows, path, style, figures);
  std::ostringstream quiet;
  const int code = draw(script, path, style, figures, false, quiet, err);
  if (code == kExitOk) err << quiet.str();
  return code;
}

int run_plot(const PlotOptions& o, const JobResultSource& job_source,
             const ScenarioResultSource& scenario_source, std::ostream& out, std::ostream& err) {
  for (const std::string& f : o.style.formats)
    if (f != "svg" && f != "png") {
      err << "error: --format: '" << f << "' is not one of svg, png\n";
      return kExitInvalidInput;
    }
  if (o.style.formats.empty()) {
    err << "error: --format: give at least one of svg, png\n";
    return kExitInvalidInput;
  }
  v1::Result result;
  std::string stem = o.name;
  std::error_code ec;
  const bool is_file = o.source == "-" || fs::is_regular_file(o.source, ec);
  if (is_file) {
    std::string text, why;
    if (!schema::read_document_text(o.source, text, why)) {
      err << "error: " << why << "\n";
      return kExitInvalidInput;
    }
    YAML::Node root;
    try {
      root = YAML::Load(text);
    } catch (const YAML::Exception& e) {
      err << "error: " << o.source << ": not valid YAML/JSON: " << e.what() << "\n";
      return kExitInvalidInput;
    }
    const bool is_batch = root.IsSequence();
    const bool is_result = root.IsMap() && root["summary"];
    if ((is_batch || is_result) && !o.overrides.empty()) {
      err << "error: --set changes a scenario; " << o.source << " is a saved "
          << (is_batch ? "batch" : "result") << ", which is plotted as it is\n";
      return kExitInvalidInput;
    }
    if (stem.empty()) stem = fs::path(o.source == "-" ? "run" : o.source).stem().string();
    if (is_batch) {
      std::vector<std::string> names;
      std::vector<BatchRow> rows;
      std::string error;
      if (!parse_batch_json(text, names, rows, error)) {
        err << "error: " << o.source << ": " << error << "\n";
        return kExitInvalidInput;
      }
      if (!prepare_dir(o.out_dir, err)) return kExitInvalidInput;
      std::vector<Figure> figures;
      const std::string path = (fs::path(o.out_dir) / sanitize(stem)).string();
      return draw(batch_plot_script(names, rows, path, o.style, figures), path, o.style, figures, o.json, out, err);
    }
    if (is_result) {
      const auto issues = schema::parse_node(root, result);
      if (!issues.empty()) {
        err << "error: " << o.source << " is not a Result:\n" << schema::format_issues(issues);
        return kExitInvalidInput;
      }
    } else {
      v1::Scenario proto;
      core::Scenario unused;
      const auto issues = schema::load_scenario(o.source, proto, unused, o.overrides);
      if (!issues.empty()) {
        err << "error: " << o.source << " is invalid:\n" << schema::format_issues(issues);
        return kExitInvalidInput;
      }
      if (const int code = scenario_source(proto, result, err); code != kExitOk) return code;
      if (o.name.empty() && !result.summary().scenario_name().empty()) stem = result.summary().scenario_name();
    }
  } else {
    if (!o.overrides.empty()) {
      err << "error: --set changes a scenario FILE; a job is plotted as it ran\n";
      return kExitInvalidInput;
    }
    const std::string& s = o.source;
    auto ends_with = [&](const std::string& suffix) {
      return s.size() > suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
    };
    const bool looks_like_path =
        s.find('/') != std::string::npos || ends_with(".yaml") || ends_with(".yml") || ends_with(".json");
    if (looks_like_path) {
      err << "error: cannot read " << s << ": no such file (a job id has no '/' or extension)\n";
      return kExitInvalidInput;
    }
    if (const int code = job_source(s, result, err); code != kExitOk) return code;
    if (stem.empty()) stem = s;
  }
  if (result.samples_size() == 0 && result.columns().t_size() > 0) schema::append_samples(result.columns(), result);
  if (result.samples_size() == 0) {
    err << "error: " << o.source << " has no samples to plot (saved with --no-samples, or cancelled before it ran)\n";
    return kExitInvalidInput;
  }
  core::Scenario scenario;
  const bool have_scenario = result.has_scenario() && schema::to_core(result.scenario(), scenario).empty();
  if (!have_scenario)
    err << "warning: " << o.source << " carries no scenario: the arm figure (link lengths, walls) is left out\n";
  if (!prepare_dir(o.out_dir, err)) return kExitInvalidInput;
  // Titles name the variant drawn: --name, else the scenario and its preset.
  const std::string title = o.name.empty() ? variant_name(result) : o.name;
  std::vector<Figure> figures;
  const std::string path = (fs::path(o.out_dir) / sanitize(stem)).string();
  const std::string script =
      run_plot_script(result, have_scenario ? &scenario : nullptr, path, o.style, figures, title);
  return draw(script, path, o.style, figures, o.json, out, err);
}

}  // namespace impactsim::client
