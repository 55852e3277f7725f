// How each null-space term of null_space_terms.hpp is computed: one kernel
// per term (src/<name>_term.cpp), and the order the controller runs them in.
#pragma once

#include <array>
#include <optional>

#include "impactsim/core/arm.hpp"
#include "impactsim/core/control_output.hpp"
#include "impactsim/core/controller_config.hpp"

namespace impactsim::core {

// What a kernel sees in one control period. N as in ArmDataT: the generic
// path's (TermInputs) or a fixed size's (the controller's fast path).
template <int N>
struct TermInputsT {
  using Vec = typename ArmSizes<N>::Vec;
  using Mat = typename ArmSizes<N>::Mat;
  const ArmModel& model;
  const ArmDataT<N>& data;
  const ControllerConfig& config;
  const Mat& projector;          // I − J⁺J
  const std::optional<Vec2>& normal;  // the wall normal that defines H
  double torque_limit_sq;        // ‖τL‖²
  // θ̈m plus the terms already added this period, in evaluation order: the
  // command so far, which a term that bounds the torque must respect.
  const Vec& committed;
  // The impulse floor's pose (impulse_floor.hpp), for the floor term;
  // nullptr when the scenario has none.
  const JointVec* floor_pose = nullptr;
  // Whether out.kappa_bound (eqs. 33-35 as printed, reported only) is
  // computed this period (Controller::set_report_kappa_bound).
  bool report_kappa_bound = true;
};
using TermInputs = TermInputsT<Eigen::Dynamic>;

// A kernel writes the term's acceleration into `acc` (and its own quantities
// into `out`) and returns whether the term can be added at all this period;
// false when it is identically zero by its settings (e.g. Kd = 0) or has
// nothing to act on (no wall). The switching rule is the controller's.
// Each is one template, compiled for every size of arm.hpp (its .cpp).
template <int N>
using TermKernelT = bool (*)(const TermInputsT<N>& in, ControlOutputT<N>& out,
                             typename ArmSizes<N>::Vec& acc);

template <int N>
bool torque_term(const TermInputsT<N>& in, ControlOutputT<N>& out, typename ArmSizes<N>::Vec& acc);   // eq. 30
template <int N>
bool impact_term(const TermInputsT<N>& in, ControlOutputT<N>& out, typename ArmSizes<N>::Vec& acc);   // eq. 36
template <int N>
bool damping_term(const TermInputsT<N>& in, ControlOutputT<N>& out, typename ArmSizes<N>::Vec& acc);  // −Kd·θ̇h
template <int N>
bool floor_term(const TermInputsT<N>& in, ControlOutputT<N>& out, typename ArmSizes<N>::Vec& acc);    // kf(I − J⁺J)(θ_floor − θ)

template <int N>
struct TermStepT {
  Term term;
  TermKernelT<N> kernel;
};
// Evaluation order. The impact term goes last: in bounded κ mode it bounds
// the torque of everything else added (damping, then the torque term), and
// eq. 34 as printed uses θ̈h1 whether or not it is added.
template <int N>
inline constexpr std::array<TermStepT<N>, kTermCount> kEvaluationOrderT = {{
    {Term::damping, &damping_term<N>},
    {Term::torque, &torque_term<N>},
    {Term::floor, &floor_term<N>},
    {Term::impact, &impact_term<N>},
}};
inline constexpr const auto& kEvaluationOrder = kEvaluationOrderT<Eigen::Dynamic>;

// Explicit instantiation of a kernel for every size (in its .cpp).
#define IMPACTSIM_TERM_KERNEL_SIZE(KERNEL, N)                                               \
  template bool KERNEL<N>(const TermInputsT<N>&, ControlOutputT<N>&, ArmSizes<N>::Vec&);
#define IMPACTSIM_TORQUE_TERM_SIZE(N) IMPACTSIM_TERM_KERNEL_SIZE(torque_term, N)
#define IMPACTSIM_IMPACT_TERM_SIZE(N) IMPACTSIM_TERM_KERNEL_SIZE(impact_term, N)
#define IMPACTSIM_DAMPING_TERM_SIZE(N) IMPACTSIM_TERM_KERNEL_SIZE(damping_term, N)
#define IMPACTSIM_FLOOR_TERM_SIZE(N) IMPACTSIM_TERM_KERNEL_SIZE(floor_term, N)

}  // namespace impactsim::core
