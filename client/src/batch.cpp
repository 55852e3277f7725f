#include "batch.hpp"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <ostream>
#include <sstream>
#include <thread>

#include "expect.hpp"
#include "text_out.hpp"
#include "impactsim/core/impulse_floor.hpp"
#include "impactsim/schema/convert.hpp"
#include "impactsim/schema/document.hpp"
#include "impactsim/schema/numbers.hpp"

namespace impactsim::client {

using schema::format_fixed;
using schema::format_general;
using schema::parse_number;
using schema::parse_number_prefix;

namespace {

std::string fmt(double v, const char* f = "%.6g") {
  char buf[64];
  std::snprintf(buf, sizeof buf, f, v);
  return buf;
}

// Table cells of one row, after the labels.
std::vector<std::string> cells(const BatchRow& row, const BatchRow* baseline, int dof) {
  std::vector<std::string> c;
  if (!row.valid) {
    c.push_back("invalid");
    return c;
  }
  const v1::Summary& s = row.summary;
  c.push_back(schema::enum_short_name(*v1::EndReason_descriptor()->FindValueByNumber(s.end_reason())));
  if (s.has_first_impact()) {
    c.push_back(fmt(s.first_impact().time(), "%.6f"));
    c.push_back(fmt(s.first_impact().h(), "%.6f"));
    c.push_back(fmt(s.first_impact().impulse(), "%.3f"));
  } else {
    c.insert(c.end(), {"-", "-", "-"});
  }
  c.push_back(s.has_impulse_floor() ? fmt(s.impulse_floor().impulse(), "%.3f") : "-");
  const std::optional<double> share = share_of_reduction(baseline, row);
  c.push_back(share ? fmt(100.0 * *share, "%.1f") + " %" : "-");
  for (int i = 0; i < dof; ++i)
    c.push_back(i < s.peak_abs_tau_size() ? fmt(s.peak_abs_tau(i), "%.1f") : "-");
  c.push_back(std::to_string(s.norm_limit_exceedances()) + "/" +
              std::to_string(s.joint_limit_exceedances()));
  c.push_back(std::to_string(s.warnings_size()));
  return c;
}

int max_dof(const std::vector<BatchRow>& rows) {
  int n = 0;
  for (const BatchRow& r : rows) n = std::max(n, r.summary.peak_abs_tau_size());
  return n;
}

std::vector<std::string> headers(const std::vector<std::string>& label_names, int dof) {
  std::vector<std::string> h = label_names;
  h.insert(h.end(), {"end", "t_impact [s]", "H [1/kg]", "impulse [N*s]", "floor [N*s]", "share"});
  for (int i = 1; i <= dof; ++i) h.push_back("peak|tau" + std::to_string(i) + "| [N*m]");
  h.push_back("over limit (norm/joint)");
  h.push_back("warnings");
  return h;
}

}  // namespace

const BatchRow* baseline_row(const std::vector<BatchRow>& rows) {
  const BatchRow* baseline = nullptr;
  for (const BatchRow& r : rows)
    if (r.valid && r.labels.size() == 1 && r.labels[0] == "baseline") baseline = &r;
  return baseline;
}

std::optional<double> share_of_reduction(const BatchRow* baseline, const BatchRow& row) {
  const v1::Summary& s = row.summary;
  if (baseline == nullptr || !row.valid || !baseline->summary.has_first_impact() || !s.has_first_impact() ||
      !s.has_impulse_floor())
    return std::nullopt;
  return core::share_of_reduction(baseline->summary.first_impact().impulse(), s.first_impact().impulse(),
                                  s.impulse_floor().impulse());
}

std::string csv_quoted(const std::string& field) {
  std::string out = "\"";
  for (char c : field) out += c == '"' ? std::string("\"\"") : std::string(1, c);  // RFC 4180
  return out + "\"";
}

bool parse_axes(const std::vector<std::string>& specs, std::vector<Axis>& axes, std::ostream& err) {
  for (const std::string& spec : specs) {
    Axis axis;
    std::string error;
    if (!parse_axis(spec, axis, error)) {
      err << "error: " << error << "\n";
      return false;
    }
    for (const Axis& earlier : axes)
      if (earlier.path == axis.path) {
        err << "error: --axis " << axis.path << " is given twice (an axis per field)\n";
        return false;
      }
    axes.push_back(std::move(axis));
  }
  if (const std::size_t points = schema::grid_size(axes); points > schema::kMaxGridPoints) {
    err << "error: --axis: the grid has " << points << " points, more than " << schema::kMaxGridPoints
        << " (split the sweep)\n";
    return false;
  }
  return true;
}

std::vector<BatchPoint> variants(const std::vector<std::string>& specs) {
  std::vector<BatchPoint> points;
  for (const std::string& spec : specs) {
    BatchPoint p;
    p.labels.push_back(spec);
    const std::vector<std::string> parts = schema::split(spec, '+');
    // Exactly `--set controller.preset=NAME` followed by the variant's own
    // overrides: the preset rule is the same as on every other path (a field
    // the file sets explicitly overrides the preset; note_preset_overrides
    // says so).
    p.assignments = {"controller.preset=" + parts[0]};
    for (std::size_t i = 1; i < parts.size(); ++i) p.assignments.push_back(parts[i]);
    points.push_back(std::move(p));
  }
  return points;
}

void note_preset_overrides(const v1::Scenario& base, const std::vector<BatchPoint>& points,
                           std::ostream& err) {
  bool sets_preset = false;
  for (const BatchPoint& p : points)
    for (const std::string& a : p.assignments) sets_preset = sets_preset || a.rfind("controller.preset=", 0) == 0;
  if (!sets_preset) return;
  const std::vector<std::string> fields = schema::explicit_preset_fields(base.controller());
  if (fields.empty()) return;
  std::string list;
  for (const std::string& f : fields) list += (list.empty() ? "controller." : ", controller.") + f;
  err << "note: the scenario sets " << list
      << " explicitly, which overrides what each preset decides (unset with --set PATH=~ or "
         "PATH=unspecified to let the preset decide)\n";
}

std::vector<BatchRow> run_local(const v1::Scenario& base, const std::vector<BatchPoint>& points,
                                int threads) {
  std::vector<BatchRow> rows(points.size());
  std::atomic<std::size_t> next{0};
  auto worker = [&] {
    for (std::size_t i = next++; i < points.size(); i = next++) {
      BatchRow& row = rows[i];
      row.labels = points[i].labels;
      v1::Scenario proto = base;
      std::vector<schema::Issue> issues;
      for (const std::string& a : points[i].assignments)
        for (auto& issue : schema::apply_assignment(proto, a)) issues.push_back(issue);
      core::Scenario scenario;
      if (issues.empty()) issues = schema::to_core(proto, scenario);
      if (!issues.empty()) {
        row.error = schema::format_issues(issues);
        continue;
      }
      row.valid = true;
      schema::to_proto(core::simulate(scenario).summary, scenario.arm.dof(), row.summary);
      row.summary.set_scenario_name(scenario.name);
    }
  };
  const unsigned hw = std::max(1u, std::thread::hardware_concurrency());
  const std::size_t n = std::min<std::size_t>(points.size(), threads > 0 ? threads : hw);
  std::vector<std::thread> pool;
  for (std::size_t t = 1; t < n; ++t) pool.emplace_back(worker);
  worker();
  for (auto& t : pool) t.join();
  return rows;
}

void print_table(const std::vector<std::string>& label_names, const std::vector<BatchRow>& rows,
                 std::ostream& out) {
  const int dof = max_dof(rows);
  std::vector<std::vector<std::string>> table{headers(label_names, dof)};
  const BatchRow* baseline = baseline_row(rows);
  for (const BatchRow& row : rows) {
    std::vector<std::string> line = row.labels;
    for (std::string& c : cells(row, baseline, dof)) line.push_back(std::move(c));
    table.push_back(std::move(line));
  }
  std::vector<std::size_t> width(table[0].size(), 0);
  for (const auto& line : table)
    for (std::size_t i = 0; i < line.size() && i < width.size(); ++i)
      width[i] = std::max(width[i], line[i].size());
  for (const auto& line : table) {
    for (std::size_t i = 0; i < line.size(); ++i) {
      const bool numeric = i >= label_names.size() + 1;
      const std::string pad(width[i] - std::min(width[i], line[i].size()), ' ');
      out << (i ? "  " : "") << (numeric ? pad + line[i] : line[i] + pad);
    }
    out << "\n";
  }
  // Each warning on a line of its own under the table, named by the row's labels.
  for (const BatchRow& r : rows)
    for (const v1::Warning& w : r.summary.warnings()) {
      out << "warning (";
      for (std::size_t i = 0; i < r.labels.size(); ++i) out << (i ? ", " : "") << r.labels[i];
      out << ") " << warning_name(w.code())
          << ": " << w.message() << "\n";
    }
  for (const BatchRow& r : rows)
    if (!r.valid) {
      out << "invalid (";
      for (std::size_t i = 0; i < r.labels.size(); ++i) out << (i ? ", " : "") << r.labels[i];
      out << "):\n" << ended_line(r.error);
    }
}

void write_csv(const std::vector<std::string>& label_names, const std::vector<BatchRow>& rows,
               std::ostream& out) {
  const int dof = max_dof(rows);
  std::vector<std::string> head = label_names;
  head.insert(head.end(), {"end_reason", "impact_time", "h_at_impact", "impulse", "floor_impulse", "share_of_reduction"});
  for (int i = 1; i <= dof; ++i) head.push_back("peak_abs_tau" + std::to_string(i));
  head.insert(head.end(), {"norm_limit_exceedances", "joint_limit_exceedances", "max_tracking_error",
                           "max_null_speed", "peak_tau_norm", "warnings", "error"});
  for (std::size_t i = 0; i < head.size(); ++i) out << (i ? "," : "") << head[i];
  out << "\n";
  const BatchRow* baseline = baseline_row(rows);
  for (const BatchRow& r : rows) {
    for (const std::string& l : r.labels) out << csv_quoted(l) << ",";
    const v1::Summary& s = r.summary;
    if (!r.valid) {
      out << "invalid,,,,,";
      for (int i = 0; i < dof; ++i) out << ",";
      std::string e = r.error;
      std::replace(e.begin(), e.end(), '\n', ';');
      out << ",,,,,,," << csv_quoted(e) << "\n";
      continue;
    }
    // Every number as to_chars writes it: the same bytes in any locale.
    auto num = [](double v) { return format_general(v, 17); };
    out << schema::enum_short_name(*v1::EndReason_descriptor()->FindValueByNumber(s.end_reason()));
    if (s.has_first_impact()) {
      out << "," << num(s.first_impact().time()) << "," << num(s.first_impact().h()) << ","
          << num(s.first_impact().impulse());
    } else {
      out << ",,,";
    }
    out << "," << (s.has_impulse_floor() ? num(s.impulse_floor().impulse()) : "");
    const std::optional<double> share = share_of_reduction(baseline, r);
    out << "," << (share ? num(*share) : "");
    for (int i = 0; i < dof; ++i) out << "," << (i < s.peak_abs_tau_size() ? num(s.peak_abs_tau(i)) : "");
    out << "," << std::to_string(s.norm_limit_exceedances()) << "," << std::to_string(s.joint_limit_exceedances())
        << "," << num(s.max_tracking_error()) << "," << num(s.max_null_speed()) << "," << num(s.peak_tau_norm())
        << ",\"";
    for (int i = 0; i < s.warnings_size(); ++i) out << (i ? ";" : "") << warning_name(s.warnings(i).code());
    out << "\",\n";
  }
}

}  // namespace impactsim::client
