#include "impactsim/schema/convert.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <tuple>

#include "impactsim/schema/document.hpp"
#include "impactsim/schema/numbers.hpp"

namespace impactsim::schema {

namespace {

constexpr double kDeg = 3.14159265358979323846 / 180.0;
// A joint angle in a radians field beyond this (one turn) is warned about.
constexpr double kMaxPlausibleRadians = 2.0 * 3.14159265358979323846;

template <typename Repeated>
bool read_vec2(const Repeated& in, const std::string& path, core::Vec2& out,
               std::vector<Issue>& issues, bool required) {
  if (in.size() == 0) {
    if (required) issues.push_back({path, "is required: give 2 numbers [x, y]"});
    return false;
  }
  if (in.size() != 2) {
    issues.push_back({path, "must have 2 entries [x, y], got " + std::to_string(in.size())});
    return false;
  }
  out = core::Vec2(in[0], in[1]);
  return true;
}

template <typename Repeated>
core::JointVec to_joint_vec(const Repeated& in, double scale) {
  core::JointVec v(std::min<int>(in.size(), core::kMaxJoints));
  for (int i = 0; i < v.size(); ++i) v[i] = in[i] * scale;
  return v;
}

// Angles and rates may be given in radians or degrees, not both.
void read_angles(const google::protobuf::RepeatedField<double>& rad,
                 const google::protobuf::RepeatedField<double>& deg, const std::string& rad_path,
                 const std::string& deg_path, core::JointVec& out, std::vector<Issue>& issues) {
  if (rad.size() > 0 && deg.size() > 0) {
    issues.push_back({deg_path, "give " + rad_path + " or " + deg_path + ", not both"});
    return;
  }
  const auto& src = deg.size() > 0 ? deg : rad;
  const std::string& path = deg.size() > 0 ? deg_path : rad_path;
  if (src.size() > core::kMaxJoints) {
    issues.push_back({path, "has " + std::to_string(src.size()) + " entries, more than the " +
                                std::to_string(core::kMaxJoints) + " joints an arm may have"});
    return;
  }
  out = to_joint_vec(src, deg.size() > 0 ? kDeg : 1.0);
}

template <typename E>
bool enum_known(int value, std::vector<Issue>& issues, const std::string& path,
                bool (*is_valid)(int)) {
  if (is_valid(value)) return true;
  issues.push_back({path, "unknown value " + std::to_string(value)});
  return false;
}

core::TermMode term_mode(v1::TermMode m, core::TermMode fallback) {
  switch (m) {
    case v1::TERM_MODE_OFF: return core::TermMode::off;
    case v1::TERM_MODE_SWITCHED: return core::TermMode::switched;
    case v1::TERM_MODE_ALWAYS: return core::TermMode::always;
    default: return fallback;
  }
}

v1::TermMode term_mode(core::TermMode m) {
  switch (m) {
    case core::TermMode::off: return v1::TERM_MODE_OFF;
    case core::TermMode::switched: return v1::TERM_MODE_SWITCHED;
    case core::TermMode::always: return v1::TERM_MODE_ALWAYS;
  }
  return v1::TERM_MODE_UNSPECIFIED;
}

// A term's mode field in the Controller message: <name>_term.
const google::protobuf::FieldDescriptor* term_mode_field(const core::TermInfo& t) {
  return v1::Controller::descriptor()->FindFieldByName(std::string(t.name) + "_term");
}

template <typename V>
void put(google::protobuf::RepeatedField<double>* out, const V& v) {
  out->Clear();
  out->Reserve(static_cast<int>(v.size()));
  for (Eigen::Index i = 0; i < v.size(); ++i) out->Add(v[i]);
}

void add_terms(core::TermSet set, google::protobuf::RepeatedField<int>& out) {
  for (const core::TermInfo& t : core::kTerms)
    if (core::contains(set, t.term)) out.Add(to_proto(t.term));
}

// How many of the fields a preset decides two configs share.
int preset_field_matches(const core::ControllerConfig& a, const core::ControllerConfig& b) {
  int m = 0;
  for (const core::TermInfo& t : core::kTerms) m += a.term_mode[t.term] == b.term_mode[t.term];
  m += a.kappa_mode == b.kappa_mode;
  m += a.kappa_fraction == b.kappa_fraction;
  m += a.null_damping == b.null_damping;
  m += a.hold_prediction == b.hold_prediction;
  m += a.floor_gain == b.floor_gain;
  m += a.torque_qp == b.torque_qp;
  return m;
}

}  // namespace

v1::Term to_proto(core::Term term) { return static_cast<v1::Term>(static_cast<int>(term) + 1); }
v1::Preset to_proto(core::Preset preset) {
  return static_cast<v1::Preset>(static_cast<int>(preset) + 1);
}
core::Preset to_core(v1::Preset preset) {
  return preset == v1::PRESET_UNSPECIFIED ? core::Preset::proposed
                                          : static_cast<core::Preset>(static_cast<int>(preset) - 1);
}

std::vector<std::string> explicit_preset_fields(const v1::Controller& controller) {
  std::vector<std::string> out;
  const google::protobuf::Reflection* r = v1::Controller::GetReflection();
  for (const std::string& name : core::preset_fields()) {
    const google::protobuf::FieldDescriptor* f = v1::Controller::descriptor()->FindFieldByName(name);
    if (f == nullptr) continue;
    const bool set = f->has_presence() ? r->HasField(controller, f) : r->GetEnumValue(controller, f) != 0;
    if (set) out.push_back(name);
  }
  return out;
}

core::TermSet term_set(const google::protobuf::RepeatedField<int>& terms) {
  core::TermSet set = 0;
  for (int t : terms)
    if (t >= 1 && t <= core::kTermCount) set |= core::term_bit(static_cast<core::Term>(t - 1));
  return set;
}

void write_preset_fields(const core::ControllerConfig& c, const core::ControllerConfig* unless_as_in,
                         v1::Controller& out) {
  const core::ControllerConfig* d = unless_as_in;
  for (const core::TermInfo& t : core::kTerms) {
    const google::protobuf::FieldDescriptor* f = term_mode_field(t);
    if (f != nullptr && (!d || d->term_mode[t.term] != c.term_mode[t.term]))
      v1::Controller::GetReflection()->SetEnumValue(&out, f, term_mode(c.term_mode[t.term]));
  }
  if (!d || d->kappa_mode != c.kappa_mode)
    out.set_kappa_mode(c.kappa_mode == core::KappaMode::bounded ? v1::KAPPA_MODE_BOUNDED
                                                                : v1::KAPPA_MODE_FIXED);
  if (!d || d->kappa_fraction != c.kappa_fraction) out.set_kappa_fraction(c.kappa_fraction);
  if (!d || d->null_damping != c.null_damping) out.set_null_damping(c.null_damping);
  if (!d || d->hold_prediction != c.hold_prediction) out.set_hold_prediction(c.hold_prediction);
  if (!d || d->floor_gain != c.floor_gain) out.set_floor_gain(c.floor_gain);
  if (!d || d->torque_qp != c.torque_qp) out.set_torque_qp(c.torque_qp);
  if (!d || d->impact_braking != c.impact_braking) out.set_impact_braking(c.impact_braking);
}

std::vector<Issue> to_core(const v1::Scenario& in, core::Scenario& out) {
  std::vector<Issue> issues;
  out = core::Scenario{};
  out.name = in.name();

  // Arm.
  const bool paper_arm = !in.has_arm() || in.arm().links_size() == 0;
  if (!paper_arm) {
    out.arm.links.clear();
    if (in.arm().links_size() > core::kMaxJoints) {
      issues.push_back({"arm.links", "must have between 2 and " + std::to_string(core::kMaxJoints) +
                                         " links, got " + std::to_string(in.arm().links_size())});
      return issues;
    }
    for (const v1::Link& l : in.arm().links()) {
      core::Link link = core::Link::rod(l.has_length() ? l.length() : 1.0,
                                        l.has_mass() ? l.mass() : 10.0);
      if (l.has_com()) link.com = l.com();
      if (l.has_inertia()) link.inertia = l.inertia();
      const std::string path = "arm.links[" + std::to_string(out.arm.links.size()) + "].angle_limit_deg";
      if (l.angle_limit_deg_size() == 2) {
        link.angle_min = l.angle_limit_deg(0) * kDeg;
        link.angle_max = l.angle_limit_deg(1) * kDeg;
      } else if (l.angle_limit_deg_size() != 0) {
        issues.push_back({path, "must have 2 entries [min, max] (degrees), got " +
                                    std::to_string(l.angle_limit_deg_size())});
      }
      // Optional bounds: set means finite (omitted means none).
      const std::string link_path = "arm.links[" + std::to_string(out.arm.links.size()) + "]";
      for (const auto& [has, value, name, target] :
           {std::tuple{l.has_impact_speed_limit(), l.impact_speed_limit(), "impact_speed_limit", &link.impact_speed_limit},
            std::tuple{l.has_impulse_limit(), l.impulse_limit(), "impulse_limit", &link.impulse_limit}}) {
        if (!has) continue;
        if (!std::isfinite(value))
          issues.push_back({link_path + "." + name, "must be a finite number > 0 (leave it out for no bound), got " +
                                                        schema::format_general(value, 6)});
        else
          *target = value;
      }
      out.arm.links.push_back(link);
    }
  }
  if (in.has_arm()) read_vec2(in.arm().gravity(), "arm.gravity", out.arm.gravity, issues, false);
  const int n = out.arm.dof();

  // Initial state.
  const v1::InitialState& init = in.initial();
  const bool has_theta = init.theta_size() > 0 || init.theta_deg_size() > 0;
  if (has_theta) {
    read_angles(init.theta(), init.theta_deg(), "initial.theta", "initial.theta_deg", out.theta0,
                issues);
  } else if (paper_arm) {
    out.theta0 = core::paper_scenario(core::Preset::proposed).theta0;
  } else {
    issues.push_back({"initial.theta", "is required for a custom arm: give theta or theta_deg, "
                                       "one angle per joint (" + std::to_string(n) + ")"});
  }
  read_angles(init.theta_dot(), init.theta_dot_deg(), "initial.theta_dot",
              "initial.theta_dot_deg", out.theta_dot0, issues);

  // Trajectory.
  switch (in.trajectory().kind_case()) {
    case v1::Trajectory::kBangBang: {
      const v1::BangBang& b = in.trajectory().bang_bang();
      out.trajectory.kind = core::Trajectory::Kind::bang_bang;
      read_vec2(b.acceleration(), "trajectory.bang_bang.acceleration", out.trajectory.acceleration,
                issues, true);
      out.trajectory.duration = b.has_duration() ? b.duration() : 2.0;
      break;
    }
    case v1::Trajectory::kQuintic: {
      const v1::Quintic& q = in.trajectory().quintic();
      out.trajectory.kind = core::Trajectory::Kind::quintic;
      read_vec2(q.end_point(), "trajectory.quintic.end_point", out.trajectory.end_point, issues,
                true);
      if (!q.has_duration())
        issues.push_back({"trajectory.quintic.duration", "is required (seconds, >= 0)"});
      out.trajectory.duration = q.duration();
      break;
    }
    case v1::Trajectory::KIND_NOT_SET:
      issues.push_back({"trajectory", "is required: set bang_bang or quintic"});
      break;
  }

  // Walls.
  for (int w = 0; w < in.walls_size(); ++w) {
    const std::string path = "walls[" + std::to_string(w) + "]";
    const v1::Wall& wall = in.walls(w);
    core::Wall cw;
    read_vec2(wall.point(), path + ".point", cw.point, issues, true);
    read_vec2(wall.normal(), path + ".normal", cw.normal, issues, true);
    cw.restitution = wall.has_restitution() ? wall.restitution() : 0.9;
    out.walls.push_back(cw);
  }

  // Controller.
  const v1::Controller& c = in.controller();
  core::ControllerConfig& cc = out.controller;
  // The preset first (core::preset_fields() are its), then every field the
  // scenario sets explicitly, the preset's among them.
  if (enum_known<v1::Preset>(c.preset(), issues, "controller.preset", v1::Preset_IsValid))
    core::apply_preset(to_core(c.preset()), cc);
  for (const core::TermInfo& t : core::kTerms) {
    const google::protobuf::FieldDescriptor* f = term_mode_field(t);
    if (f == nullptr) continue;  // a term with no mode field: its default (convert_test fails)
    const int value = v1::Controller::GetReflection()->GetEnumValue(c, f);
    if (enum_known<v1::TermMode>(value, issues, "controller." + f->name(), v1::TermMode_IsValid))
      cc.term_mode[t.term] = term_mode(static_cast<v1::TermMode>(value), cc.term_mode[t.term]);
  }
  if (c.has_kappa()) cc.kappa = c.kappa();
  if (enum_known<v1::KappaMode>(c.kappa_mode(), issues, "controller.kappa_mode",
                                v1::KappaMode_IsValid) &&
      c.kappa_mode() != v1::KAPPA_MODE_UNSPECIFIED)
    cc.kappa_mode = c.kappa_mode() == v1::KAPPA_MODE_BOUNDED ? core::KappaMode::bounded
                                                             : core::KappaMode::fixed;
  if (c.has_kappa_fraction()) cc.kappa_fraction = c.kappa_fraction();
  read_vec2(c.kp(), "controller.kp", cc.kp, issues, false);
  read_vec2(c.kv(), "controller.kv", cc.kv, issues, false);
  if (c.torque_limit_size() > core::kMaxJoints) {
    issues.push_back({"controller.torque_limit", "must have " + std::to_string(n) +
                                                     " entries (one per joint), got " +
                                                     std::to_string(c.torque_limit_size())});
  } else if (c.torque_limit_size() > 0) {
    cc.torque_limit = to_joint_vec(c.torque_limit(), 1.0);
  } else {
    cc.torque_limit = core::JointVec::Constant(n, core::kDefaultTorqueLimit);
  }
  cc.saturate = c.saturate();
  if (enum_known<v1::GeneralizedInverse>(c.inverse(), issues, "controller.inverse",
                                         v1::GeneralizedInverse_IsValid))
    cc.inverse = c.inverse() == v1::GENERALIZED_INVERSE_INERTIA_SQUARED
                     ? core::GeneralizedInverse::inertia_squared
                     : core::GeneralizedInverse::pseudoinverse;
  if (c.has_impact_wall()) cc.impact_wall = c.impact_wall();
  if (c.has_null_damping()) cc.null_damping = c.null_damping();
  if (c.has_hold_prediction()) cc.hold_prediction = c.hold_prediction();
  if (c.has_floor_gain()) cc.floor_gain = c.floor_gain();
  if (c.has_torque_qp()) cc.torque_qp = c.torque_qp();
  if (c.has_impact_braking()) cc.impact_braking = c.impact_braking();

  // Simulation.
  const v1::SimulationSettings& s = in.simulation();
  core::SimulationConfig& sc = out.simulation;
  if (s.has_dt()) sc.dt = s.dt();
  if (enum_known<v1::Integrator>(s.integrator(), issues, "simulation.integrator",
                                 v1::Integrator_IsValid))
    sc.integrator = s.integrator() == v1::INTEGRATOR_SEMI_IMPLICIT_EULER
                        ? core::Integrator::semi_implicit_euler
                        : core::Integrator::rk4;
  if (enum_known<v1::ControlHold>(s.control_hold(), issues, "simulation.control_hold",
                                  v1::ControlHold_IsValid))
    sc.control_hold = s.control_hold() == v1::CONTROL_HOLD_PER_STAGE ? core::ControlHold::per_stage
                                                                     : core::ControlHold::zoh;
  sc.duration = s.has_duration() ? s.duration() : out.trajectory.duration;
  if (enum_known<v1::OnImpact>(s.on_impact(), issues, "simulation.on_impact",
                               v1::OnImpact_IsValid))
    sc.on_impact = s.on_impact() == v1::ON_IMPACT_REBOUND ? core::OnImpact::rebound
                                                          : core::OnImpact::stop;
  if (s.has_sample_every()) sc.sample_every = s.sample_every();
  if (s.has_singular_threshold()) sc.singular_threshold = s.singular_threshold();
  if (s.has_contact_speed()) sc.contact_speed = s.contact_speed();
  if (s.has_max_impacts()) sc.max_impacts = s.max_impacts();

  // Health thresholds.
  const v1::HealthThresholds& h = in.health();
  auto threshold = [&](bool has, double v, const char* name, std::optional<double>& to) {
    if (!has) return;
    if (!(std::isfinite(v) && v > 0.0))
      issues.push_back({std::string("health.") + name, "must be a finite number > 0"});
    to = v;
  };
  threshold(h.has_tracking_error(), h.tracking_error(), "tracking_error", out.health.tracking_error);
  threshold(h.has_impact_offset(), h.impact_offset(), "impact_offset", out.health.impact_offset);
  threshold(h.has_null_speed(), h.null_speed(), "null_speed", out.health.null_speed);
  // Radians that look like degrees: a warning, not an error.
  for (int i = 0; i < init.theta_size(); ++i) {
    if (!(std::abs(init.theta(i)) > kMaxPlausibleRadians)) continue;
    core::Warning w;
    w.code = core::WarningCode::angle_in_degrees;
    w.quantity = "|initial.theta[" + std::to_string(i) + "]|, rad";
    w.value = std::abs(init.theta(i));
    w.threshold = kMaxPlausibleRadians;
    w.joint = i;
    w.field = "initial.theta";
    w.message = "initial.theta[" + std::to_string(i) + "] = " + json_number(init.theta(i)) +
                " rad is more than a turn: if it is in degrees, write initial.theta_deg";
    out.input_warnings.push_back(w);
  }

  // Stream options (used by the server only; checked everywhere).
  const v1::StreamOptions& st = in.stream();
  if (st.has_publish_every() && st.publish_every() < 1)
    issues.push_back({"stream.publish_every", "must be >= 1, got " + std::to_string(st.publish_every())});
  if (st.has_realtime_factor() && !(std::isfinite(st.realtime_factor()) && st.realtime_factor() >= 0))
    issues.push_back({"stream.realtime_factor", "must be a finite number >= 0 (0: as fast as possible)"});

  if (issues.empty()) {
    issues = core::validate(out);
  } else {
    // Report the physical rules too, except those that only restate a
    // missing or malformed field.
    for (Issue& i : core::validate(out)) {
      bool duplicate = false;
      for (const Issue& j : issues)
        duplicate = duplicate || i.path.rfind(j.path, 0) == 0 || j.path.rfind(i.path, 0) == 0;
      if (!duplicate) issues.push_back(std::move(i));
    }
  }
  return issues;
}

v1::Scenario to_proto(const core::Scenario& in) {
  // The preset that decides most of what the config holds, and explicitly
  // only the preset fields where the config differs from it: so that a file
  // written from it and then given another preset gets that preset.
  core::Preset best = core::Preset::proposed;
  int best_matches = -1;
  for (core::Preset p : core::kPresets) {
    const int m = preset_field_matches(in.controller, core::preset_config(p));
    if (m > best_matches) {
      best = p;
      best_matches = m;
    }
  }
  return to_proto(in, best);
}

v1::Scenario to_proto(const core::Scenario& in, core::Preset preset_named) {
  v1::Scenario out;
  out.set_name(in.name);
  for (const core::Link& l : in.arm.links) {
    v1::Link* link = out.mutable_arm()->add_links();
    link->set_length(l.length);
    link->set_mass(l.mass);
    link->set_com(l.com);
    link->set_inertia(l.inertia);
    if (std::isfinite(l.angle_min) || std::isfinite(l.angle_max)) {
      link->add_angle_limit_deg(l.angle_min / kDeg);
      link->add_angle_limit_deg(l.angle_max / kDeg);
    }
    if (std::isfinite(l.impact_speed_limit)) link->set_impact_speed_limit(l.impact_speed_limit);
    if (std::isfinite(l.impulse_limit)) link->set_impulse_limit(l.impulse_limit);
  }
  put(out.mutable_arm()->mutable_gravity(), in.arm.gravity);
  put(out.mutable_initial()->mutable_theta(), in.theta0);
  if (in.theta_dot0.size() > 0) put(out.mutable_initial()->mutable_theta_dot(), in.theta_dot0);
  if (in.trajectory.kind == core::Trajectory::Kind::bang_bang) {
    put(out.mutable_trajectory()->mutable_bang_bang()->mutable_acceleration(),
        in.trajectory.acceleration);
    out.mutable_trajectory()->mutable_bang_bang()->set_duration(in.trajectory.duration);
  } else {
    put(out.mutable_trajectory()->mutable_quintic()->mutable_end_point(), in.trajectory.end_point);
    out.mutable_trajectory()->mutable_quintic()->set_duration(in.trajectory.duration);
  }
  for (const core::Wall& w : in.walls) {
    v1::Wall* wall = out.add_walls();
    put(wall->mutable_point(), w.point);
    put(wall->mutable_normal(), w.normal);
    wall->set_restitution(w.restitution);
  }
  if (in.health.tracking_error) out.mutable_health()->set_tracking_error(*in.health.tracking_error);
  if (in.health.impact_offset) out.mutable_health()->set_impact_offset(*in.health.impact_offset);
  if (in.health.null_speed) out.mutable_health()->set_null_speed(*in.health.null_speed);
  const core::ControllerConfig& c = in.controller;
  v1::Controller* pc = out.mutable_controller();
  pc->set_preset(to_proto(preset_named));
  const core::ControllerConfig preset = core::preset_config(preset_named);
  write_preset_fields(c, &preset, *pc);
  pc->set_kappa(c.kappa);
  put(pc->mutable_kp(), c.kp);
  put(pc->mutable_kv(), c.kv);
  put(pc->mutable_torque_limit(), c.torque_limit.size() == in.arm.dof()
                                      ? c.torque_limit
                                      : core::JointVec::Constant(in.arm.dof(), core::kDefaultTorqueLimit));
  pc->set_saturate(c.saturate);
  pc->set_inverse(c.inverse == core::GeneralizedInverse::inertia_squared
                      ? v1::GENERALIZED_INVERSE_INERTIA_SQUARED
                      : v1::GENERALIZED_INVERSE_PSEUDOINVERSE);
  pc->set_impact_wall(c.impact_wall);
  const core::SimulationConfig& s = in.simulation;
  v1::SimulationSettings* ps = out.mutable_simulation();
  ps->set_dt(s.dt);
  ps->set_integrator(s.integrator == core::Integrator::semi_implicit_euler
                         ? v1::INTEGRATOR_SEMI_IMPLICIT_EULER
                         : v1::INTEGRATOR_RK4);
  ps->set_control_hold(s.control_hold == core::ControlHold::per_stage ? v1::CONTROL_HOLD_PER_STAGE
                                                                      : v1::CONTROL_HOLD_ZOH);
  ps->set_duration(s.duration);
  ps->set_on_impact(s.on_impact == core::OnImpact::rebound ? v1::ON_IMPACT_REBOUND
                                                           : v1::ON_IMPACT_STOP);
  ps->set_sample_every(s.sample_every);
  ps->set_singular_threshold(s.singular_threshold);
  ps->set_contact_speed(s.contact_speed);
  ps->set_max_impacts(s.max_impacts);
  return out;
}

void to_proto(const core::ImpactEvent& in, v1::ImpactEvent& out) {
  out.set_wall(in.wall);
  out.set_step(in.step);
  out.set_time(in.time);
  put(out.mutable_theta(), in.theta);
  put(out.mutable_theta_dot(), in.theta_dot);
  put(out.mutable_delta_theta_dot(), in.delta_theta_dot);
  put(out.mutable_x(), in.x);
  put(out.mutable_xdot(), in.xdot);
  out.set_h(in.h);
  out.set_impulse(in.impulse);
  out.set_effective_mass(in.effective_mass);
  put(out.mutable_theta_dot_after(), in.theta_dot_after);
  put(out.mutable_joint_impulse(), in.joint_impulse);
}

void to_proto(const core::Sample& in, v1::Sample& out) {
  out.set_t(in.t);
  put(out.mutable_theta(), in.theta);
  put(out.mutable_theta_dot(), in.theta_dot);
  put(out.mutable_theta_ddot(), in.theta_ddot);
  put(out.mutable_tau(), in.tau);
  put(out.mutable_x(), in.x);
  put(out.mutable_xdot(), in.xdot);
  put(out.mutable_x_desired(), in.x_desired);
  out.set_h(in.h);
  out.set_kappa(in.kappa);
  if (in.kappa_max) out.set_kappa_max(*in.kappa_max);
  add_terms(in.terms, *out.mutable_terms_added());
  out.set_tau_norm(in.tau_norm);
}

void to_proto(const core::Summary& in, int dof, v1::Summary& out) {
  switch (in.end_reason) {
    case core::EndReason::impact: out.set_end_reason(v1::END_REASON_IMPACT); break;
    case core::EndReason::duration: out.set_end_reason(v1::END_REASON_DURATION); break;
    case core::EndReason::sustained_contact:
      out.set_end_reason(v1::END_REASON_SUSTAINED_CONTACT);
      break;
    case core::EndReason::cancelled: out.set_end_reason(v1::END_REASON_CANCELLED); break;
    case core::EndReason::failed: out.set_end_reason(v1::END_REASON_FAILED); break;
  }
  if (in.failure) {
    v1::Failure* f = out.mutable_failure();
    switch (in.failure->kind) {
      case core::Failure::Kind::invalid_scenario:
        f->set_kind(v1::FAILURE_KIND_INVALID_SCENARIO);
        break;
      case core::Failure::Kind::non_finite: f->set_kind(v1::FAILURE_KIND_NON_FINITE); break;
      case core::Failure::Kind::singular: f->set_kind(v1::FAILURE_KIND_SINGULAR); break;
      case core::Failure::Kind::diverged: f->set_kind(v1::FAILURE_KIND_DIVERGED); break;
    }
    f->set_quantity(in.failure->quantity);
    if (in.failure->joint >= 0) f->set_joint(in.failure->joint);
    f->set_step(in.failure->step);
    f->set_time(in.failure->time);
    f->set_message(in.failure->message);
  }
  out.set_redundant(in.redundant);
  out.set_note(in.note);
  out.set_steps(in.steps);
  out.set_end_time(in.end_time);
  out.set_impact_count(in.impact_count);
  if (in.first_impact) to_proto(*in.first_impact, *out.mutable_first_impact());
  put(out.mutable_peak_abs_tau(), in.peak_abs_tau);
  out.set_peak_tau_norm(in.peak_tau_norm);
  out.set_torque_limit_norm(in.torque_limit_norm);
  out.set_norm_limit_exceedances(in.norm_limit_exceedances);
  out.set_joint_limit_exceedances(in.joint_limit_exceedances);
  out.set_max_tracking_error(in.max_tracking_error);
  out.set_max_null_speed(in.max_null_speed);
  for (std::size_t set = 0; set < core::kTermSetCount; ++set) {
    if (in.branches.periods[set] == 0) continue;
    v1::BranchCount* b = out.add_branches();
    b->set_terms(static_cast<std::uint32_t>(set));
    add_terms(static_cast<core::TermSet>(set), *b->mutable_terms_added());
    b->set_periods(in.branches.periods[set]);
  }
  if (in.kappa_max_initial) out.set_kappa_max_initial(*in.kappa_max_initial);
  out.set_dof(dof);
  if (in.peak_abs_tau_after_impact.size() > 0) put(out.mutable_peak_abs_tau_after_impact(), in.peak_abs_tau_after_impact);
  out.set_joint_limit_exceedances_after_impact(in.joint_limit_exceedances_after_impact);
  if (in.peak_abs_delta_theta_dot.size() > 0) {
    put(out.mutable_peak_abs_delta_theta_dot(), in.peak_abs_delta_theta_dot);
    put(out.mutable_peak_abs_theta_dot_after(), in.peak_abs_theta_dot_after);
    put(out.mutable_peak_abs_joint_impulse(), in.peak_abs_joint_impulse);
  }
  out.set_impact_limit_exceedances(in.impact_limit_exceedances);
  out.set_task_over_limit_periods(in.task_over_limit_periods);
  out.set_qp_not_converged_periods(in.qp_not_converged_periods);
  if (in.impulse_floor) {
    const core::ImpulseFloor& f = *in.impulse_floor;
    v1::ImpulseFloor* pf = out.mutable_impulse_floor();
    pf->set_wall(f.wall);
    pf->set_time(f.time);
    put(pf->mutable_contact(), f.contact);
    put(pf->mutable_velocity(), f.velocity);
    pf->set_normal_speed(f.normal_speed);
    pf->set_h_max(f.maximum.h);
    pf->set_impulse(f.impulse);
    put(pf->mutable_theta(), f.maximum.theta);
    pf->set_certified(f.maximum.certified);
    pf->set_resolution(f.maximum.resolution);
    pf->set_gradient(f.maximum.gradient);
    pf->set_evaluations(f.maximum.evaluations);
    pf->set_on_bound(f.maximum.on_bound);
  }
  for (const core::Warning& w : in.warnings) {
    v1::Warning* pw = out.add_warnings();
    pw->set_code(static_cast<v1::WarningCode>(static_cast<int>(w.code) + 1));
    pw->set_quantity(w.quantity);
    pw->set_value(w.value);
    pw->set_threshold(w.threshold);
    if (w.time) pw->set_time(*w.time);
    if (w.joint >= 0) pw->set_joint(w.joint);
    if (w.link >= 0) pw->set_link(w.link);
    if (w.wall >= 0) pw->set_wall(w.wall);
    pw->set_periods(w.periods);
    pw->set_field(w.field);
    pw->set_message(w.message);
  }
}

void to_proto(const core::Result& in, const std::string& scenario_name, v1::Result& out,
              bool include_samples, int sample_every) {
  out.Clear();
  to_proto(in.summary, in.samples.dof(), *out.mutable_summary());
  out.mutable_summary()->set_scenario_name(scenario_name);
  for (const core::ImpactEvent& ev : in.impacts) to_proto(ev, *out.add_impacts());
  if (!include_samples) return;
  const std::size_t every = static_cast<std::size_t>(std::max(1, sample_every));
  const std::size_t count = in.samples.size();
  out.mutable_samples()->Reserve(static_cast<int>(count / every + 1));
  for (std::size_t i = 0; i < count; i += every) to_proto(in.samples.at(i), *out.add_samples());
  // Keep the final sample (the impact instant) whatever the thinning.
  if (count > 0 && (count - 1) % every != 0) to_proto(in.samples.at(count - 1), *out.add_samples());
}

void to_columns(const core::SampleTable& in, int sample_every, v1::SampleColumns& out) {
  out.Clear();
  const int n = in.dof();
  out.set_dof(n);
  const std::size_t count = in.size();
  const std::size_t every = static_cast<std::size_t>(std::max(1, sample_every));
  const int rows = static_cast<int>(count == 0 ? 0 : (count - 1) / every + 1 + ((count - 1) % every != 0));
  // Every column sized once and written in place, row by row from the
  // table's own storage (a Sample per row and an Add per value cost as
  // much as a fifth of a full-sample job); not zeroed first (Resize's
  // memset was 5 % of a full-result sweep's server time), every value is
  // written below.
  auto sized = [](auto* field, int size) {
    field->Reserve(size);
    return field->AddNAlreadyReserved(size);
  };
  double* t = sized(out.mutable_t(), rows);
  double* h = sized(out.mutable_h(), rows);
  double* kappa = sized(out.mutable_kappa(), rows);
  double* kappa_max = sized(out.mutable_kappa_max(), rows);
  double* tau_norm = sized(out.mutable_tau_norm(), rows);
  std::uint32_t* terms = sized(out.mutable_terms_added(), rows);
  double* joint[4] = {sized(out.mutable_theta(), rows * n), sized(out.mutable_theta_dot(), rows * n),
                      sized(out.mutable_theta_ddot(), rows * n), sized(out.mutable_tau(), rows * n)};
  double* task[3] = {sized(out.mutable_x(), rows * 2), sized(out.mutable_xdot(), rows * 2),
                     sized(out.mutable_x_desired(), rows * 2)};
  int r = 0;
  auto emit = [&](std::size_t i) {
    const core::SampleTable::Row s = in.row(i);
    t[r] = s.t;
    h[r] = s.h;
    kappa[r] = s.kappa;
    kappa_max[r] = s.kappa_max;
    tau_norm[r] = s.tau_norm;
    terms[r] = s.terms;
    for (int b = 0; b < 4; ++b) std::copy(s.joints + b * n, s.joints + (b + 1) * n, joint[b] + r * n);
    for (int b = 0; b < 3; ++b) {
      task[b][2 * r] = s.task[2 * b];
      task[b][2 * r + 1] = s.task[2 * b + 1];
    }
    ++r;
  };
  for (std::size_t i = 0; i < count; i += every) emit(i);
  // Keep the final sample (the impact instant) whatever the thinning.
  if (count > 0 && (count - 1) % every != 0) emit(count - 1);
}

int rows(const v1::SampleColumns& c) { return c.t_size(); }

namespace {

// f(from, to, width) for every column of a batch, in field order (the
// Term column too: `from` is a RepeatedField of doubles or of ints).
template <typename F>
void for_each_column(const v1::SampleColumns& in, v1::SampleColumns& out, F&& f) {
  const int n = in.dof();
  f(in.t(), out.mutable_t(), 1);
  f(in.theta(), out.mutable_theta(), n);
  f(in.theta_dot(), out.mutable_theta_dot(), n);
  f(in.theta_ddot(), out.mutable_theta_ddot(), n);
  f(in.tau(), out.mutable_tau(), n);
  f(in.x(), out.mutable_x(), 2);
  f(in.xdot(), out.mutable_xdot(), 2);
  f(in.x_desired(), out.mutable_x_desired(), 2);
  f(in.h(), out.mutable_h(), 1);
  f(in.kappa(), out.mutable_kappa(), 1);
  f(in.kappa_max(), out.mutable_kappa_max(), 1);
  f(in.terms_added(), out.mutable_terms_added(), 1);
  f(in.tau_norm(), out.mutable_tau_norm(), 1);
}

}  // namespace

void slice(const v1::SampleColumns& in, int begin, int end, v1::SampleColumns& out) {
  out.Clear();
  out.set_dof(in.dof());
  out.set_first_index(in.first_index() + begin);
  for_each_column(in, out, [&](const auto& from, auto* to, int width) {
    to->Reserve((end - begin) * width);
    to->Add(from.begin() + begin * width, from.begin() + end * width);
  });
}

int thinned_rows(const v1::SampleColumns& in, int every) {
  const int count = rows(in);
  every = std::max(1, every);
  if (count == 0) return 0;
  return (count - 1) / every + 1 + ((count - 1) % every != 0 ? 1 : 0);
}

void thinned_slice(const v1::SampleColumns& in, int every, int begin, int end, v1::SampleColumns& out) {
  every = std::max(1, every);
  const int count = rows(in);
  const int last = thinned_rows(in, every) - 1;
  // Thinned row j is row j·every of `in`, but for a last one of its own.
  auto source = [&](int j) { return j == last ? count - 1 : j * every; };
  out.Clear();
  out.set_dof(in.dof());
  out.set_first_index(begin);
  for_each_column(in, out, [&](const auto& from, auto* to, int width) {
    to->Reserve((end - begin) * width);
    for (int j = begin; j < end; ++j) to->Add(from.begin() + source(j) * width, from.begin() + (source(j) + 1) * width);
  });
}

void thin(const v1::SampleColumns& in, int every, v1::SampleColumns& out) {
  if (std::max(1, every) == 1) {
    out = in;
    return;
  }
  thinned_slice(in, every, 0, thinned_rows(in, every), out);
}

void append_samples(const v1::SampleColumns& in, v1::Result& out) {
  const int n = in.dof();
  const int count = rows(in);
  out.mutable_samples()->Reserve(out.samples_size() + count);
  auto part = [&](const google::protobuf::RepeatedField<double>& from,
                  google::protobuf::RepeatedField<double>* to, int r, int width) {
    to->Add(from.begin() + r * width, from.begin() + (r + 1) * width);
  };
  for (int r = 0; r < count; ++r) {
    v1::Sample* s = out.add_samples();
    s->set_t(in.t(r));
    part(in.theta(), s->mutable_theta(), r, n);
    part(in.theta_dot(), s->mutable_theta_dot(), r, n);
    part(in.theta_ddot(), s->mutable_theta_ddot(), r, n);
    part(in.tau(), s->mutable_tau(), r, n);
    part(in.x(), s->mutable_x(), r, 2);
    part(in.xdot(), s->mutable_xdot(), r, 2);
    part(in.x_desired(), s->mutable_x_desired(), r, 2);
    s->set_h(in.h(r));
    s->set_kappa(in.kappa(r));
    if (!std::isnan(in.kappa_max(r))) s->set_kappa_max(in.kappa_max(r));
    add_terms(in.terms_added(r), *s->mutable_terms_added());
    s->set_tau_norm(in.tau_norm(r));
  }
}

std::vector<Issue> to_core(const v1::StateQuery& in, const core::Scenario& scenario,
                           core::StateQuery& out, const std::string& path) {
  std::vector<Issue> issues;
  const int n = scenario.arm.dof();
  const std::string p = path.empty() ? "" : path + ".";
  auto joint_field = [&](const google::protobuf::RepeatedField<double>& f, const char* name,
                         bool required, core::JointVec& v) {
    if (f.size() == 0 && !required) {
      v = core::JointVec::Zero(n);
      return;
    }
    if (f.size() != n) {
      issues.push_back({p + name, "must have " + std::to_string(n) + " entries (one per joint), got " +
                                      std::to_string(f.size())});
      return;
    }
    v = to_joint_vec(f, 1.0);
    for (int i = 0; i < n; ++i)
      if (!std::isfinite(v[i]))
        issues.push_back({p + name + "[" + std::to_string(i) + "]", "must be a finite number"});
  };
  auto angles = [&](const google::protobuf::RepeatedField<double>& rad,
                    const google::protobuf::RepeatedField<double>& deg, const char* rad_name,
                    const char* deg_name, bool required, core::JointVec& v) {
    if (rad.size() > 0 && deg.size() > 0) {
      issues.push_back({p + deg_name, std::string("give ") + rad_name + " or " + deg_name + ", not both"});
      return;
    }
    if (deg.size() == 0) return joint_field(rad, rad_name, required, v);
    joint_field(deg, deg_name, required, v);
    if (v.size() == n) v *= kDeg;
  };
  angles(in.theta(), in.theta_deg(), "theta", "theta_deg", true, out.theta);
  angles(in.theta_dot(), in.theta_dot_deg(), "theta_dot", "theta_dot_deg", false, out.theta_dot);
  if (!issues.empty()) return issues;
  core::ArmData data(scenario.arm);
  core::kinematics(scenario.arm, data, out.theta);
  out.target.x = data.joints.col(n);
  out.target.xdot = data.jacobian * out.theta_dot;
  out.target.xddot = core::Vec2::Zero();
  auto task_field = [&](const google::protobuf::RepeatedField<double>& f, const char* name,
                        core::Vec2& v) {
    if (f.size() == 0) return;
    if (read_vec2(f, p + name, v, issues, false) && !v.allFinite())
      issues.push_back({p + name, "must be finite numbers"});
  };
  task_field(in.x_desired(), "x_desired", out.target.x);
  task_field(in.xdot_desired(), "xdot_desired", out.target.xdot);
  task_field(in.xddot_desired(), "xddot_desired", out.target.xddot);
  return issues;
}

void to_proto(const core::StateEvaluation& in, v1::StateEvaluation& out) {
  const int n = static_cast<int>(in.bias.size());
  out.Clear();
  for (int r = 0; r < n; ++r)
    for (int c = 0; c < n; ++c) out.add_mass_matrix(in.mass(r, c));
  put(out.mutable_bias(), in.bias);
  for (int r = 0; r < 2; ++r)
    for (int c = 0; c < n; ++c) out.add_jacobian(in.jacobian(r, c));
  put(out.mutable_jdot_thetadot(), in.jdot_qdot);
  const core::ControlOutput& c = in.control;
  out.set_h(c.h);
  put(out.mutable_grad_h(), c.grad_h);
  if (auto k = c.kappa_bound.max()) out.set_kappa_max(*k);
  out.set_kappa(c.kappa);
  put(out.mutable_thdd_min_norm(), c.thdd_min_norm);
  put(out.mutable_thetadot_null(), c.thetadot_null);
  for (const core::TermInfo& t : core::kTerms) {
    v1::TermEvaluation* te = out.add_terms();
    te->set_term(to_proto(t.term));
    put(te->mutable_acceleration(), c.term_acceleration[t.term]);
    te->set_switch_product(c.switch_product[t.term]);
    te->set_added(core::contains(c.added, t.term));
  }
  add_terms(c.added, *out.mutable_terms_added());
  put(out.mutable_impact_direction(), c.impact_direction);
  put(out.mutable_thdd_command(), c.thdd_command);
  put(out.mutable_tau(), c.tau);
}

std::vector<Issue> load_scenario(const std::string& path, v1::Scenario& proto,
                                 core::Scenario& scenario,
                                 const std::vector<std::string>& overrides) {
  std::vector<Issue> issues = load_document(path, proto);
  for (const std::string& o : overrides) {
    for (Issue& i : apply_assignment(proto, o)) {
      i.message = "--set " + o + ": " + i.message;
      issues.push_back(std::move(i));
    }
  }
  if (!issues.empty()) return issues;
  return to_core(proto, scenario);
}

}  // namespace impactsim::schema
