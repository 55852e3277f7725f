#include "local_commands.hpp"

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>

#include "batch.hpp"
#include "ci.hpp"
#include "exit_codes.hpp"
#include "monte_carlo.hpp"
#include "impactsim/schema/convert.hpp"
#include "impactsim/schema/document.hpp"
#include "report.hpp"
#include "text_out.hpp"

namespace impactsim::client {

namespace {

int invalid(std::ostream& err, const std::string& what, const std::vector<schema::Issue>& issues) {
  err << "error: " << what << " is invalid:\n";
  for (const schema::Issue& i : issues)
    err << "  " << (i.path.empty() ? "" : i.path + ": ") << i.message << "\n";
  return kExitInvalidInput;
}

}  // namespace

int run_simulate(const SimulateOptions& o, std::ostream& out, std::ostream& err) {
  std::vector<Expectation> expectations;
  if (!parse_expectations(o.expectations, expectations, err)) return kExitInvalidInput;
  v1::Scenario proto;
  core::Scenario scenario;
  const auto issues = schema::load_scenario(o.file, proto, scenario, o.overrides);
  if (!issues.empty()) return invalid(err, o.file, issues);
  v1::Result reference;
  if (!o.reference_path.empty() && !load_reference(o.reference_path, proto, reference, err))
    return kExitInvalidInput;
  if (!expectations_fit(expectations, scenario.arm.dof(), !o.reference_path.empty(), err))
    return kExitInvalidInput;

  const core::Result result = core::simulate(scenario);
  v1::Result message;
  schema::to_proto(result, scenario.name, message, o.include_samples || !o.csv_path.empty());
  // As loaded, the overrides applied: as a server keeps it (review: with
  // every default written out, a field derived from another, a link's com
  // from its length, no longer followed a later --set of it).
  *message.mutable_scenario() = proto;

  if (!o.csv_path.empty()) {
    std::ofstream csv;
    if (!open_output(o.csv_path, csv, err)) return kExitInvalidInput;
    write_samples_csv(message, csv, &scenario.arm);
    if (!close_output(o.csv_path, csv, err)) return kExitInvalidInput;
  }
  if (o.json) {
    if (!o.include_samples) message.clear_samples();
    out << schema::to_json(message) << "\n";
  } else {
    out << format_summary(message.summary());
    if (!o.csv_path.empty()) out << "samples         " << o.csv_path << "\n";
  }
  const int code = result.summary.end_reason == core::EndReason::failed ? kExitJobFailed : kExitOk;
  NamedRun run{scenario.name.empty() ? o.file : scenario.name, true, "", message.summary(), 0};
  const VerdictOptions verdict{"impactctl simulate", o.junit_path, o.strict,
                               o.reference_path.empty() ? nullptr : &reference.summary()};
  return finish_expectations(expectations, {run}, verdict, code, err);
}

int run_eval(const EvalOptions& o, std::ostream& out, std::ostream& err) {
  v1::Scenario proto;
  core::Scenario scenario;
  auto issues = schema::load_scenario(o.file, proto, scenario, o.overrides);
  if (!issues.empty()) return invalid(err, o.file, issues);

  std::ifstream file;
  std::istream* in = &std::cin;
  if (o.states_path != "-") {
    file.open(o.states_path);
    if (!file) {
      err << "error: cannot read " << o.states_path << ": " << std::strerror(errno) << "\n";
      return kExitInvalidInput;
    }
    in = &file;
  }
  // Read and check every line before evaluating any, so that a bad line
  // never leaves a partial output.
  std::vector<core::StateQuery> queries;
  std::string line;
  int number = 0;
  while (std::getline(*in, line)) {
    ++number;
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    const std::string where = "line " + std::to_string(number);
    v1::StateQuery q;
    auto line_issues = schema::parse_document(line, q);
    core::StateQuery query;
    if (line_issues.empty()) line_issues = schema::to_core(q, scenario, query);
    for (auto& i : line_issues) issues.push_back({where + (i.path.empty() ? "" : ": " + i.path), i.message});
    queries.push_back(query);
  }
  if (!issues.empty()) return invalid(err, o.states_path, issues);

  for (const core::StateQuery& q : queries) {
    v1::StateEvaluation ev;
    schema::to_proto(*core::evaluate_state(scenario, q), ev);  // both checked above
    if (o.json) {
      out << schema::to_json(ev, {0, true}) << "\n";
    } else {
      out << "H = " << ev.h() << "  kappa_max = "
          << (ev.has_kappa_max() ? std::to_string(ev.kappa_max()) : std::string("none"))
          << "  terms added: " << core::describe(schema::term_set(ev.terms_added())) << "  tau = [";
      for (int i = 0; i < ev.tau_size(); ++i) out << (i ? ", " : "") << ev.tau(i);
      out << "]\n";
    }
  }
  return kExitOk;
}

namespace {

int run_batch(const BatchOptions& o, const std::vector<std::string>& label_names,
              const std::vector<BatchPoint>& points, std::ostream& out, std::ostream& err) {
  v1::Scenario proto;
  core::Scenario scenario;
  const auto issues = schema::load_scenario(o.file, proto, scenario, o.overrides);
  if (!issues.empty()) return invalid(err, o.file, issues);
  note_preset_overrides(proto, points, err);
  std::vector<Expectation> expectations;
  if (!parse_expectations(o.expectations, expectations, err)) return kExitInvalidInput;
  if (!expectations_fit(expectations, scenario.arm.dof(), false, err)) return kExitInvalidInput;
  return finish_batch(o, label_names, run_local(proto, points, o.threads), out, err);
}

}  // namespace

int finish_batch(const BatchOptions& o, const std::vector<std::string>& label_names,
                 const std::vector<BatchRow>& rows, std::ostream& out, std::ostream& err) {
  std::vector<Expectation> expectations;
  if (!parse_expectations(o.expectations, expectations, err)) return kExitInvalidInput;
  if (!o.csv_path.empty()) {
    std::ofstream csv;
    if (!open_output(o.csv_path, csv, err)) return kExitInvalidInput;
    write_csv(label_names, rows, csv);
    if (!close_output(o.csv_path, csv, err)) return kExitInvalidInput;
  }
  if (o.json) {
    out << "[";
    const BatchRow* baseline = baseline_row(rows);
    for (std::size_t i = 0; i < rows.size(); ++i) {
      out << (i ? ",\n " : "\n ") << "{";
      for (std::size_t l = 0; l < label_names.size(); ++l)
        out << json_string(label_names[l]) << ": " << json_string(rows[i].labels[l]) << ", ";
      if (rows[i].valid) {
        if (const std::optional<double> share = share_of_reduction(baseline, rows[i]))
          out << "\"share_of_reduction\": " << schema::json_number(*share) << ", ";
        out << "\"summary\": " << schema::to_json(rows[i].summary, {0, true}) << "}";
      } else {
        out << "\"error\": " << json_string(rows[i].error) << "}";
      }
    }
    out << "\n]\n";
  } else if (o.random > 0) {
    print_trial_statistics(trial_statistics(rows), out);
    for (const BatchRow& r : rows)
      if (!r.valid) out << "invalid (trial " << (r.labels.empty() ? "?" : r.labels[0]) << "):\n" << ended_line(r.error);
  } else {
    print_table(label_names, rows, out);
  }
  // A figure that cannot be drawn (gnuplot missing) still leaves the
  // expectations checked and the JUnit report written (review: it returned
  // before them); its exit code, 2, wins as usual.
  int plot_code = kExitOk;
  if (!o.plot_dir.empty()) {
    // compare: FILE-compare; sweep: FILE-sweep-AXIS, so that sweeps of one file over
    // different axes do not overwrite each other's figures.
    const bool compare = label_names.size() == 1 && label_names[0] == "variant";
    const std::string stem = std::filesystem::path(o.file == "-" ? "batch" : o.file).stem().string() +
                             (compare         ? "-compare"
                              : o.random > 0 ? "-trials"
                                             : "-sweep-" + (label_names.empty() ? "" : label_names[0]));
    plot_code = write_batch_plots(o.plot_dir, stem, o.plot_style, label_names, rows, err);
  }
  bool any_invalid = false, any_failed = false;
  std::vector<NamedRun> runs;
  for (const BatchRow& r : rows) {
    any_invalid = any_invalid || !r.valid;
    any_failed = any_failed || !ran_to_its_end(r.summary);
    std::string name;
    for (const std::string& l : r.labels) name += (name.empty() ? "" : " ") + l;
    runs.push_back({name, r.valid, r.error, r.summary, 0});
  }
  const int code = plot_code != kExitOk ? plot_code
                   : any_invalid         ? kExitInvalidInput
                   : any_failed          ? kExitJobFailed
                                         : kExitOk;
  return finish_expectations(expectations, runs, VerdictOptions{"impactctl", o.junit_path, o.strict, nullptr},
                             code, err);
}

int run_compare(const BatchOptions& o, std::ostream& out, std::ostream& err) {
  return run_batch(o, {"variant"}, variants(o.variants), out, err);
}

bool sweep_mode_ok(const BatchOptions& o, std::ostream& err) {
  if (o.random > 0 && !o.axes.empty()) {
    err << "error: give --axis (a grid) or --random (Monte Carlo trials), not both\n";
    return false;
  }
  if (o.random == 0 && o.axes.empty()) {
    err << "error: sweep needs --axis PATH=VALUES (repeatable) or --random N with --perturb\n";
    return false;
  }
  if (o.random < 0) {
    err << "error: --random must be >= 1, got " << o.random << "\n";
    return false;
  }
  if (o.random == 0 && !o.perturb.empty()) {
    err << "error: --perturb needs --random N\n";
    return false;
  }
  return true;
}

int run_sweep(const BatchOptions& o, std::ostream& out, std::ostream& err) {
  if (!sweep_mode_ok(o, err)) return kExitInvalidInput;
  if (o.random > 0) {
    v1::Scenario proto;
    core::Scenario scenario;
    const auto issues = schema::load_scenario(o.file, proto, scenario, o.overrides);
    if (!issues.empty()) return invalid(err, o.file, issues);
    std::vector<Expectation> expectations;
    if (!parse_expectations(o.expectations, expectations, err)) return kExitInvalidInput;
    if (!expectations_fit(expectations, scenario.arm.dof(), false, err)) return kExitInvalidInput;
    schema::TrialPlan plan;
    if (!plan_trials(proto, o.random, o.seed, o.perturb, plan, err)) return kExitInvalidInput;
    return finish_batch(o, plan.label_names, run_local(plan.canonical, plan.points, o.threads), out, err);
  }
  std::vector<Axis> axes;
  if (!parse_axes(o.axes, axes, err)) return kExitInvalidInput;
  std::vector<std::string> names;
  for (const Axis& a : axes) names.push_back(a.path);
  return run_batch(o, names, grid(axes), out, err);
}

int run_print_default(bool json, std::ostream& out) {
  const v1::Scenario s = schema::to_proto(core::paper_scenario(core::Preset::proposed));
  if (json) {
    out << schema::to_json(s) << "\n";
    return kExitOk;
  }
  // YAML is a superset of JSON: the same document, commented for people. The
  // fields the preset decides are not written as if the user had set them:
  // they are listed, commented, with the preset's values.
  const core::Preset preset = schema::to_core(s.controller().preset());
  v1::Controller decided;
  schema::write_preset_fields(core::preset_config(preset), nullptr, decided);
  out << "# impactsim scenario: the paper's proposed run with every default written out.\n"
         "# Field reference: proto/impactsim/v1/scenario.proto. Angles in rad here;\n"
         "# initial.theta_deg takes degrees instead. Enum values: their short names.\n"
         "# controller.preset (" << core::to_string(preset) << ") decides these fields; one set in\n"
         "# controller overrides it, and another preset sets its own values:\n";
  std::vector<const google::protobuf::FieldDescriptor*> fields;
  decided.GetReflection()->ListFields(decided, &fields);
  for (const google::protobuf::FieldDescriptor* f : fields) {
    const google::protobuf::Reflection* r = decided.GetReflection();
    out << "#   " << f->name() << ": ";
    switch (f->cpp_type()) {
      case google::protobuf::FieldDescriptor::CPPTYPE_ENUM: out << schema::enum_short_name(*r->GetEnum(decided, f)); break;
      case google::protobuf::FieldDescriptor::CPPTYPE_DOUBLE: out << schema::json_number(r->GetDouble(decided, f)); break;
      case google::protobuf::FieldDescriptor::CPPTYPE_BOOL: out << (r->GetBool(decided, f) ? "true" : "false"); break;
      default: out << "?"; break;
    }
    out << "\n";
  }
  out      << schema::to_json(s) << "\n";
  return kExitOk;
}

}  // namespace impactsim::client
