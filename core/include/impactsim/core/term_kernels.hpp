// How each null-space term of null_space_terms.hpp is computed: one kernel
// per term (src/<name>_term.cpp), and the order the controller runs them in.
#pragma once

#include <array>
#include <optional>

#include "impactsim/core/arm.hpp"
#include "impactsim/core/control_output.hpp"
#include "impactsim/core/controller_config.hpp"

namespace impactsim::core {

// What a kernel sees in one control period.
struct TermInputs {
  const ArmModel& model;
  const ArmData& data;
  const ControllerConfig& config;
  const JointMat& projector;     // I − J⁺J
  const std::optional<Vec2>& normal;  // the wall normal that defines H
  double torque_limit_sq;        // ‖τL‖²
  // θ̈m plus the terms already added this period, in evaluation order: the
  // command so far, which a term that bounds the torque must respect.
  const JointVec& committed;
  // The impulse floor's pose (impulse_floor.hpp), for the floor term;
  // nullptr when the scenario has none.
  const JointVec* floor_pose = nullptr;
};

// A kernel writes the term's acceleration into `acc` (and its own quantities
// into `out`) and returns whether the term can be added at all this period;
// false when it is identically zero by its settings (e.g. Kd = 0) or has
// nothing to act on (no wall). The switching rule is the controller's.
using TermKernel = bool (*)(const TermInputs& in, ControlOutput& out, JointVec& acc);

bool torque_term(const TermInputs& in, ControlOutput& out, JointVec& acc);   // eq. 30
bool impact_term(const TermInputs& in, ControlOutput& out, JointVec& acc);   // eq. 36
bool damping_term(const TermInputs& in, ControlOutput& out, JointVec& acc);  // −Kd·θ̇h
bool floor_term(const TermInputs& in, ControlOutput& out, JointVec& acc);    // kf(I − J⁺J)(θ_floor − θ)

struct TermStep {
  Term term;
  TermKernel kernel;
};
// Evaluation order. The impact term goes last: in bounded κ mode it bounds
// the torque of everything else added (damping, then the torque term), and
// eq. 34 as printed uses θ̈h1 whether or not it is added.
inline constexpr std::array<TermStep, kTermCount> kEvaluationOrder = {{
    {Term::damping, &damping_term},
    {Term::torque, &torque_term},
    {Term::floor, &floor_term},
    {Term::impact, &impact_term},
}};

}  // namespace impactsim::core
