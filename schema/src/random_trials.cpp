#include "impactsim/schema/random_trials.hpp"

#include <google/protobuf/descriptor.h>
#include <google/protobuf/message.h>

#include <cmath>
#include <cstdlib>

#include "impactsim/schema/document.hpp"
#include "impactsim/schema/numbers.hpp"

namespace impactsim::schema {

namespace pb = google::protobuf;

namespace {

constexpr double kPi = 3.14159265358979323846;

// splitmix64 (Steele, Lea, Flood 2014): the same numbers on every platform,
// unlike the standard library's distributions.
struct SplitMix {
  std::uint64_t state;
  std::uint64_t next() {
    std::uint64_t z = (state += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
  }
  // Uniform in [−1, 1), 53 bits.
  double symmetric() { return static_cast<double>(next() >> 11) * 0x1.0p-52 - 1.0; }
};

// One perturbed value: its concrete path, the numbers it holds now, and
// whether it is a whole list (written "[a, b]") or one number.
struct Leaf {
  std::string path;
  std::vector<double> values;
  bool list = false;
  // Set when the path is a *_deg field the canonical scenario keeps in
  // radians (initial.theta_deg ↔ initial.theta): that field is cleared and
  // the whole list written in degrees.
  std::string radians_path;
  // With radians_path, or for an entry of a list the scenario file leaves
  // out: the one entry perturbed (-1: all of them).
  int entry = -1;
  // The list's other unit the file gives it in (initial.theta_deg for a
  // perturbed initial.theta): cleared before the list is written.
  std::string cleared_path;
};

struct Segment {
  std::string name;
  int index = -1;     // -1: none
  bool all = false;   // [*]
};

bool parse_segments(const std::string& path, std::vector<Segment>& out, std::string& error) {
  for (const std::string& part : split(path, '.')) {
    Segment s;
    const std::size_t bracket = part.find('[');
    s.name = part.substr(0, bracket);
    if (s.name.empty()) {
      error = "empty field name in '" + path + "'";
      return false;
    }
    if (bracket != std::string::npos) {
      const std::string inside = part.substr(bracket + 1, part.size() - bracket - 2);
      if (part.back() != ']' || inside.empty()) {
        error = "malformed index in '" + part + "' (expected name[N] or name[*])";
        return false;
      }
      if (inside == "*") {
        s.all = true;
      } else {
        char* end = nullptr;
        const long v = std::strtol(inside.c_str(), &end, 10);
        if (*end != '\0' || v < 0 || v > 1000000) {
          error = "malformed index in '" + part + "' (expected name[N] or name[*])";
          return false;
        }
        s.index = static_cast<int>(v);
      }
    }
    out.push_back(std::move(s));
  }
  return true;
}

// Every leaf `segments` names in `msg` (the [*] expanded), or an error.
bool leaves(const pb::Message& msg, const std::vector<Segment>& segments, std::size_t at, const std::string& walked,
            std::vector<Leaf>& out, std::string& error) {
  const Segment& s = segments[at];
  const pb::Descriptor* d = msg.GetDescriptor();
  const pb::FieldDescriptor* f = d->FindFieldByName(s.name);
  const std::string here = walked.empty() ? s.name : walked + "." + s.name;
  if (f == nullptr) {
    std::string known;
    for (int i = 0; i < d->field_count(); ++i) known += (i ? ", " : "") + d->field(i)->name();
    error = here + ": unknown field (known fields: " + known + ")";
    return false;
  }
  const pb::Reflection* r = msg.GetReflection();
  const bool last = at + 1 == segments.size();
  if ((s.index >= 0 || s.all) && !f->is_repeated()) {
    error = here + ": is not a list, it takes no index";
    return false;
  }
  const int size = f->is_repeated() ? r->FieldSize(msg, f) : 0;
  if (s.index >= size && f->is_repeated() && f->cpp_type() == pb::FieldDescriptor::CPPTYPE_MESSAGE) {
    error = here + ": index " + std::to_string(s.index) + " is out of range (" + std::to_string(size) + " entries)";
    return false;
  }
  if (f->cpp_type() == pb::FieldDescriptor::CPPTYPE_MESSAGE) {
    if (last) {
      error = here + ": is a message; name a number in it";
      return false;
    }
    if (!f->is_repeated()) {
      if (!r->HasField(msg, f)) {
        error = here + ": not in the scenario";
        return false;
      }
      return leaves(r->GetMessage(msg, f), segments, at + 1, here, out, error);
    }
    if (s.index < 0 && !s.all) {
      error = here + ": is a list: give an index, " + here + "[N] or " + here + "[*]";
      return false;
    }
    if (s.all && size == 0) {
      error = here + "[*]: the list is empty, there is nothing to perturb";
      return false;
    }
    for (int i = s.all ? 0 : s.index; i < (s.all ? size : s.index + 1); ++i)
      if (!leaves(r->GetRepeatedMessage(msg, f, i), segments, at + 1, here + "[" + std::to_string(i) + "]", out,
                  error))
        return false;
    return true;
  }
  if (!last) {
    error = here + ": is a number, it has no fields";
    return false;
  }
  if (f->cpp_type() != pb::FieldDescriptor::CPPTYPE_DOUBLE) {
    error = here + ": only numbers (double fields) can be perturbed";
    return false;
  }
  if (!f->is_repeated()) {
    if (!r->HasField(msg, f)) {
      error = here + ": has no value to perturb, even with the scenario's defaults written out (a field the "
                     "preset decides? set it explicitly)";
      return false;
    }
    out.push_back({here, {r->GetDouble(msg, f)}, false, "", -1, ""});
    return true;
  }
  std::string radians;
  const pb::FieldDescriptor* from = f;
  // initial.theta_deg of a scenario written in radians: read initial.theta.
  if (size == 0 && f->name().size() > 4 && f->name().compare(f->name().size() - 4, 4, "_deg") == 0) {
    if (const pb::FieldDescriptor* rad = d->FindFieldByName(f->name().substr(0, f->name().size() - 4));
        rad != nullptr && rad->is_repeated() && rad->cpp_type() == pb::FieldDescriptor::CPPTYPE_DOUBLE &&
        r->FieldSize(msg, rad) > 0) {
      from = rad;
      radians = (walked.empty() ? "" : walked + ".") + rad->name();
    }
  }
  const int n = r->FieldSize(msg, from);
  const double scale = from == f ? 1.0 : 180.0 / kPi;
  if (s.index >= n) {
    error = here + ": index " + std::to_string(s.index) + " is out of range (" + std::to_string(n) + " entries)";
    return false;
  }
  if (s.index >= 0 && radians.empty()) {
    out.push_back({here + "[" + std::to_string(s.index) + "]", {r->GetRepeatedDouble(msg, f, s.index)}, false, "", -1, ""});
    return true;
  }
  if (n == 0) {
    error = here + ": is empty, nothing to perturb";
    return false;
  }
  Leaf leaf;
  leaf.path = here;
  leaf.list = true;
  leaf.radians_path = radians;
  leaf.entry = s.index;
  for (int i = 0; i < n; ++i) leaf.values.push_back(r->GetRepeatedDouble(msg, from, i) * scale);
  out.push_back(std::move(leaf));
  return true;
}

std::string number(double v) { return format_general(v, 17); }

// The number of entries of the list `path` (no index on its last segment)
// in `msg`: 0 when a message on the way is not there.
int list_size(const pb::Message& msg, const std::string& path) {
  std::vector<Segment> segments;
  std::string error;
  if (!parse_segments(path, segments, error)) return 0;
  const pb::Message* at = &msg;
  for (std::size_t k = 0; k < segments.size(); ++k) {
    const pb::FieldDescriptor* f = at->GetDescriptor()->FindFieldByName(segments[k].name);
    if (f == nullptr) return 0;
    const pb::Reflection* r = at->GetReflection();
    if (k + 1 == segments.size()) return f->is_repeated() ? r->FieldSize(*at, f) : 0;
    if (f->cpp_type() != pb::FieldDescriptor::CPPTYPE_MESSAGE) return 0;
    if (f->is_repeated()) {
      if (segments[k].index < 0 || segments[k].index >= r->FieldSize(*at, f)) return 0;
      at = &r->GetRepeatedMessage(*at, f, segments[k].index);
    } else {
      if (!r->HasField(*at, f)) return 0;
      at = &r->GetMessage(*at, f);
    }
  }
  return 0;
}

// The paper's arm, which a file gets by leaving the arm out, written into
// `doc` as a file would write it: each link's length and mass, and its
// centre of mass and inertia only where they are not the rod's that those
// two give (so that they follow a perturbed length or mass); and the
// initial angles, which a custom arm needs.
void write_default_arm(const v1::Scenario& defaulted, v1::Scenario& doc) {
  v1::Arm* arm = doc.mutable_arm();
  for (v1::Link link : defaulted.arm().links()) {
    const core::Link rod = core::Link::rod(link.length(), link.mass());
    if (link.com() == rod.com) link.clear_com();
    if (link.inertia() == rod.inertia) link.clear_inertia();
    *arm->add_links() = std::move(link);
  }
  if (doc.initial().theta_size() == 0 && doc.initial().theta_deg_size() == 0)
    *doc.mutable_initial()->mutable_theta() = defaulted.initial().theta();
}

// Makes `leaf`, found in the scenario with its defaults written out, a
// value that can be written into `doc`, the scenario as its file gives it,
// as --set would write it: an entry of a list the file leaves out (or
// gives in the other unit) becomes the whole list with that entry drawn,
// and a link of the paper's arm makes the arm written out.
bool fit_to_document(Leaf& leaf, const v1::Scenario& defaulted, v1::Scenario& doc, std::string& error) {
  if (leaf.path.rfind("arm.links[", 0) == 0 && doc.arm().links_size() == 0) write_default_arm(defaulted, doc);
  const std::string list = leaf.list                   ? leaf.path
                           : leaf.path.back() == ']' ? leaf.path.substr(0, leaf.path.rfind('['))
                                                      : std::string();
  if (list.empty()) return true;
  if (!leaf.list) {
    const int index = std::atoi(leaf.path.c_str() + list.size() + 1);
    if (list_size(doc, list) > index && list_size(doc, list + "_deg") == 0) return true;
    std::vector<Segment> segments;
    std::vector<Leaf> whole;
    if (!parse_segments(list, segments, error) || !leaves(defaulted, segments, 0, "", whole, error)) return false;
    whole[0].entry = index;
    leaf = std::move(whole[0]);
  }
  if (leaf.radians_path.empty() && list_size(doc, leaf.path + "_deg") > 0) leaf.cleared_path = leaf.path + "_deg";
  return true;
}

}  // namespace

bool parse_perturbation(const std::string& spec, Perturbation& p, std::string& error) {
  const std::size_t eq = spec.find('=');
  if (eq == std::string::npos || eq == 0) {
    error = "'" + spec + "' is not PATH=±AMOUNT (e.g. walls[0].restitution=±0.05 or arm.links[*].mass=±2%)";
    return false;
  }
  p.path = spec.substr(0, eq);
  std::string rest = spec.substr(eq + 1);
  if (rest.rfind("\xC2\xB1", 0) == 0) {
    rest = rest.substr(2);
  } else if (rest.rfind("+-", 0) == 0) {
    rest = rest.substr(2);
  } else {
    error = "'" + spec + "': the amount must start with ± or +- (e.g. " + p.path + "=±0.01)";
    return false;
  }
  p.relative = !rest.empty() && rest.back() == '%';
  if (p.relative) rest.pop_back();
  double amount = 0.0;
  if (!parse_number(rest, amount) || !std::isfinite(amount) || amount < 0.0) {
    error = "'" + spec + "': the amount must be a finite number >= 0, got '" + rest + "'";
    return false;
  }
  if (p.relative && amount >= 100.0) {
    error = "'" + spec + "': a relative amount must be below 100 %";
    return false;
  }
  p.amount = amount;
  return true;
}

std::vector<Issue> random_trials(const v1::Scenario& base, const std::vector<Perturbation>& perturbations,
                                 long long trials, std::uint64_t seed, TrialPlan& plan) {
  if (trials < 1 || trials > kMaxTrials)
    return {{"random", "the number of trials must be in 1.." + std::to_string(kMaxTrials) + ", got " +
                           std::to_string(trials)}};
  if (perturbations.empty()) return {{"perturb", "is required: at least one perturbation"}};
  if (static_cast<int>(perturbations.size()) > kMaxPerturbations)
    return {{"perturb", std::to_string(perturbations.size()) + " perturbations, more than the limit of " +
                            std::to_string(kMaxPerturbations)}};
  core::Scenario converted;
  std::vector<Issue> issues = to_core(base, converted);
  if (!issues.empty()) return issues;
  plan = TrialPlan();
  // A perturbation's nominal value is read with every default written out;
  // the values drawn are written into the scenario as given, so that what
  // derives from a perturbed field (a link's inertia from its mass,
  // simulation.duration from the trajectory's) follows it as with --set.
  v1::Scenario defaulted = to_proto(converted);
  if (base.has_stream()) *defaulted.mutable_stream() = base.stream();
  plan.canonical = base;
  std::vector<Leaf> all;
  std::vector<const Perturbation*> owner;
  for (std::size_t k = 0; k < perturbations.size(); ++k) {
    std::vector<Segment> segments;
    std::string error;
    std::vector<Leaf> found;
    if (!parse_segments(perturbations[k].path, segments, error) ||
        !leaves(defaulted, segments, 0, "", found, error)) {
      issues.push_back({"perturb[" + std::to_string(k) + "]", error});
      continue;
    }
    for (Leaf& l : found) {
      if (!fit_to_document(l, defaulted, plan.canonical, error)) {
        issues.push_back({"perturb[" + std::to_string(k) + "]", error});
        break;
      }
      all.push_back(std::move(l));
      owner.push_back(&perturbations[k]);
    }
  }
  if (!issues.empty()) return issues;
  // One field, one perturbation: two of them would write the same list (an
  // angle list kept in radians is written whole, in degrees) or the same
  // number, and the later would undo the earlier.
  for (std::size_t a = 0; a < all.size(); ++a)
    for (std::size_t b = 0; b < a; ++b) {
      auto field = [](const Leaf& l) { return l.radians_path.empty() ? l.path : l.radians_path; };
      // "walls[0].point[1]" → "walls[0].point": the list an entry is of.
      auto base = [](const std::string& p) { return !p.empty() && p.back() == ']' ? p.substr(0, p.rfind('[')) : p; };
      const std::string fa = field(all[a]), fb = field(all[b]);
      const bool same = fa == fb || (!all[a].radians_path.empty() && base(all[b].path) == all[a].radians_path) ||
                        (!all[b].radians_path.empty() && base(all[a].path) == all[b].radians_path) ||
                        (all[a].list && base(all[b].path) == all[a].path) || (all[b].list && base(all[a].path) == all[b].path);
      if (!same) continue;
      const auto k = [&](std::size_t i) { return static_cast<std::size_t>(owner[i] - perturbations.data()); };
      issues.push_back({"perturb[" + std::to_string(k(a)) + "]",
                        all[a].path + " is also perturbed by perturb[" + std::to_string(k(b)) +
                            "]: perturb a field once (the whole list, e.g. " +
                            base(all[a].path) + "=±A, draws each entry)"});
    }
  if (!issues.empty()) return issues;
  plan.label_names.push_back("trial");
  for (const Leaf& l : all)
    plan.label_names.push_back(l.entry < 0 ? l.path : l.path + "[" + std::to_string(l.entry) + "]");
  plan.points.reserve(static_cast<std::size_t>(trials));
  for (long long t = 0; t < trials; ++t) {
    SplitMix rng{seed};
    rng.state = rng.next() ^ (0xD1B54A32D192ED03ull * static_cast<std::uint64_t>(t + 1));
    GridPoint point;
    point.labels.push_back(std::to_string(t));
    for (std::size_t k = 0; k < all.size(); ++k) {
      const Leaf& leaf = all[k];
      const Perturbation& p = *owner[k];
      auto draw = [&](double v) {
        const double r = rng.symmetric();
        return p.relative ? v * (1.0 + p.amount / 100.0 * r) : v + p.amount * r;
      };
      std::string value, label;
      if (leaf.list) {
        std::vector<double> v = leaf.values;
        for (std::size_t i = 0; i < v.size(); ++i)
          if (leaf.entry < 0 || static_cast<int>(i) == leaf.entry) v[i] = draw(v[i]);
        for (std::size_t i = 0; i < v.size(); ++i) value += (i ? ", " : "[") + number(v[i]);
        value += "]";
        label = leaf.entry < 0 ? value : number(v[static_cast<std::size_t>(leaf.entry)]);
      } else {
        value = label = number(draw(leaf.values[0]));
      }
      if (!leaf.radians_path.empty()) point.assignments.push_back(leaf.radians_path + "=[]");
      if (!leaf.cleared_path.empty()) point.assignments.push_back(leaf.cleared_path + "=[]");
      point.assignments.push_back(leaf.path + "=" + value);
      point.labels.push_back(label);
    }
    plan.points.push_back(std::move(point));
  }
  return {};
}

}  // namespace impactsim::schema
