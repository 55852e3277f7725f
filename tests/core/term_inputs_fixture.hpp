// One control period's inputs to a term kernel, built by hand (J⁺ and the
// projector computed here, independently of the controller).
#pragma once

#include <optional>
#include <random>

#include <Eigen/LU>

#include "impactsim/core/impact.hpp"
#include "impactsim/core/term_kernels.hpp"
#include "test_arms.hpp"

namespace impactsim::core::testing {

struct KernelSetup {
  ArmModel arm;
  ArmData data;
  ControllerConfig config;
  JointMat projector;
  std::optional<Vec2> normal = Vec2(-1, 0);
  JointVec committed;
  std::optional<JointVec> floor_pose;
  ControlOutput out;

  KernelSetup(const ArmModel& a, const JointVec& q, const JointVec& qd)
      : arm(a), data(arm) {
    const int n = arm.dof();
    compute_all(arm, data, q, qd);
    const Eigen::MatrixXd J = data.jacobian;
    const Eigen::MatrixXd Jplus = J.transpose() * (J * J.transpose()).inverse();
    projector = Eigen::MatrixXd::Identity(n, n) - Jplus * J;
    out.thetadot_null = projector * qd;
    out.thdd_min_norm = JointVec::Zero(n);
    for (const TermInfo& t : kTerms) out.term_acceleration[t.term] = JointVec::Zero(n);
    committed = JointVec::Zero(n);
    ImpactModel im;
    im.grad_h = JointVec::Zero(n);
    im.inv_inertia_normal = JointVec::Zero(n);
    impact_model(arm, data, *normal, im);
    out.h = im.h;
    out.grad_h = im.grad_h;
  }
  TermInputs inputs() const {
    return TermInputs{arm, data, config, projector, normal, config.torque_limit.size() == arm.dof()
                                                               ? config.torque_limit.squaredNorm()
                                                               : 3.0e6,
                      committed, floor_pose ? &*floor_pose : nullptr};
  }
};

}  // namespace impactsim::core::testing
