// Presets: named controller variants. A preset decides exactly the fields
// preset_fields() names, every one of them, and nothing else; a field the
// scenario sets explicitly overrides it. schema/ applies that rule, so it
// holds on every path (simulate, run, compare, sweep, plot, ci, the server).
#pragma once

#include <array>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "impactsim/core/controller_config.hpp"

namespace impactsim::core {

enum class Preset {
  min_norm,  // every term off: θ̈d = θ̈m
  baseline,  // torque term switched, impact term off: Chung et al. [9]
  proposed,  // torque and impact terms switched: the paper's algorithm
  // Not the paper's: torque term switched, impact term always on with κ
  // bounded every period (fraction 0.5 of the eq. 35 / per-joint bound),
  // null-space damping 50 1/s, hold prediction and the torque QP, which
  // holds the whole command within τL, damping included (docs/reproduction.md).
  robust,
  // Not the paper's: the torque QP (ControllerConfig::torque_qp) over a
  // command that tracks the task and moves, in the null space, toward the
  // impulse floor's pose (floor term, kf = kQpFloorGain, damped by
  // kQpNullDamping, critically); the torque and impact terms off.
  qp,
};
inline constexpr std::array<Preset, 5> kPresets = {Preset::min_norm, Preset::baseline, Preset::proposed,
                                                   Preset::robust, Preset::qp};
// The qp preset's floor spring and its damping (2·√kf: critical).
inline constexpr double kQpFloorGain = 4.0;    // 1/s²: a time constant 1/√kf = 0.5 s
inline constexpr double kQpNullDamping = 4.0;   // 1/s

// The scenario names (controller.<name>) of the fields a preset decides:
// <term>_term for every term of the list, kappa_mode, kappa_fraction,
// null_damping, hold_prediction, floor_gain, torque_qp.
std::vector<std::string> preset_fields();

// Sets every field of preset_fields() to the preset's value.
void apply_preset(Preset preset, ControllerConfig& config);
ControllerConfig preset_config(Preset preset);
std::string_view to_string(Preset preset);
std::optional<Preset> parse_preset(std::string_view name);

}  // namespace impactsim::core
