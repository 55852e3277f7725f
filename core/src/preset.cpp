#include "impactsim/core/preset.hpp"

namespace impactsim::core {

std::vector<std::string> preset_fields() {
  std::vector<std::string> fields;
  for (const TermInfo& t : kTerms) fields.push_back(std::string(t.name) + "_term");
  for (const char* f : {"kappa_mode", "kappa_fraction", "null_damping", "hold_prediction", "floor_gain", "torque_qp"})
    fields.emplace_back(f);
  return fields;
}

void apply_preset(Preset preset, ControllerConfig& config) {
  // Every preset starts from ControllerConfig's defaults (which are the
  // proposed algorithm's) for the fields it decides; each case says where it
  // differs.
  const ControllerConfig defaults;
  config.term_mode = defaults.term_mode;
  config.kappa_mode = defaults.kappa_mode;
  config.kappa_fraction = defaults.kappa_fraction;
  config.null_damping = defaults.null_damping;
  config.hold_prediction = defaults.hold_prediction;
  config.floor_gain = defaults.floor_gain;
  config.torque_qp = defaults.torque_qp;
  switch (preset) {
    case Preset::min_norm:
      for (const TermInfo& t : kTerms) config.term_mode[t.term] = TermMode::off;
      break;
    case Preset::baseline: config.term_mode[Term::impact] = TermMode::off; break;
    case Preset::proposed: break;
    case Preset::robust:
      config.term_mode[Term::impact] = TermMode::always;
      config.kappa_mode = KappaMode::bounded;
      config.kappa_fraction = 0.5;
      config.null_damping = 50.0;
      config.hold_prediction = true;
      config.torque_qp = true;  // the bound covers the whole command, damping included
      break;
    case Preset::qp:
      config.term_mode[Term::torque] = TermMode::off;
      config.term_mode[Term::impact] = TermMode::off;
      config.term_mode[Term::damping] = TermMode::always;
      config.term_mode[Term::floor] = TermMode::always;
      config.floor_gain = kQpFloorGain;
      config.null_damping = kQpNullDamping;
      config.torque_qp = true;
      break;
  }
}

ControllerConfig preset_config(Preset preset) {
  ControllerConfig config;
  apply_preset(preset, config);
  return config;
}

std::string_view to_string(Preset preset) {
  switch (preset) {
    case Preset::min_norm: return "min_norm";
    case Preset::baseline: return "baseline";
    case Preset::proposed: return "proposed";
    case Preset::robust: return "robust";
    case Preset::qp: return "qp";
  }
  return "?";
}

std::optional<Preset> parse_preset(std::string_view name) {
  for (Preset p : kPresets)
    if (to_string(p) == name) return p;
  return std::nullopt;
}

}  // namespace impactsim::core
