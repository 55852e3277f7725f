#include "impactsim/core/arm.hpp"

#include <algorithm>
#include <cmath>

namespace impactsim::core {

Link Link::rod(double length, double mass) {
  return Link{length, mass, length / 2.0, mass * length * length / 12.0};
}

ArmModel ArmModel::paper() {
  ArmModel m;
  m.links = {Link::rod(1.0, 10.0), Link::rod(1.0, 10.0), Link::rod(1.0, 10.0)};
  return m;
}

ArmData::ArmData(const ArmModel& model)
    : n(model.dof()),
      abs_angle(JointVec::Zero(n)),
      joints(PointList::Zero(2, n + 1)),
      coms(TaskJointMat::Zero(2, n)),
      jacobian(TaskJointMat::Zero(2, n)),
      abs_rate(JointVec::Zero(n)),
      joint_vel(PointList::Zero(2, n + 1)),
      com_vel(TaskJointMat::Zero(2, n)),
      mass(JointMat::Identity(n, n)),
      bias(JointVec::Zero(n)),
      mass_factor(n),
      scratch_acc(TaskJointMat::Zero(2, n)),
      scratch_force(TaskJointMat::Zero(2, n)) {}

void kinematics(const ArmModel& model, ArmData& data, const JointVec& theta) {
  const int n = data.n;
  double phi = 0.0;
  data.joints.col(0).setZero();
  for (int i = 0; i < n; ++i) {
    phi += theta[i];
    data.abs_angle[i] = phi;
    const Vec2 u(std::cos(phi), std::sin(phi));
    const Vec2 base = data.joints.col(i);
    data.coms.col(i) = base + model.links[i].com * u;
    data.joints.col(i + 1) = base + model.links[i].length * u;
  }
  // eq. 2: column j of J is ẑ × (tip − p_j), the tip velocity per unit θ̇_j.
  const Vec2 tip = data.joints.col(n);
  for (int j = 0; j < n; ++j) data.jacobian.col(j) = perp(tip - data.joints.col(j));
}

void velocities(const ArmModel& model, ArmData& data, const JointVec& theta_dot) {
  (void)model;
  const int n = data.n;
  double omega = 0.0;
  Vec2 v = Vec2::Zero();
  Vec2 jdot_qdot = Vec2::Zero();
  data.joint_vel.col(0).setZero();
  for (int i = 0; i < n; ++i) {
    omega += theta_dot[i];
    data.abs_rate[i] = omega;
    const Vec2 base = data.joints.col(i);
    const Vec2 r_com = data.coms.col(i) - base;
    const Vec2 r_link = data.joints.col(i + 1) - base;
    data.com_vel.col(i) = v + omega * perp(r_com);
    v += omega * perp(r_link);
    data.joint_vel.col(i + 1) = v;
    // Tip acceleration with θ̈ = 0 is the sum of centripetal terms.
    jdot_qdot -= omega * omega * r_link;
  }
  data.jdot_qdot = jdot_qdot;
}

namespace {

// Backward Newton-Euler pass given each link's angular acceleration (α) and
// centre-of-mass linear acceleration (data.scratch_acc).
void newton_euler_backward(const ArmModel& model, ArmData& data, const JointVec& alpha,
                           JointVec& tau) {
  // Force and moment that link i exerts on link i+1 through joint i+1.
  Vec2 f_next = Vec2::Zero();
  double n_next = 0.0;
  for (int i = data.n - 1; i >= 0; --i) {
    const Link& link = model.links[i];
    const Vec2 base = data.joints.col(i);
    const Vec2 r_com = data.coms.col(i) - base;
    const Vec2 r_link = data.joints.col(i + 1) - base;
    const Vec2 f_inertial = link.mass * data.scratch_acc.col(i);
    const Vec2 f = f_inertial + f_next;
    // Moment balance about joint i: τ_i − τ_{i+1} − r_link × f_{i+1} = I α + r_com × m a_com.
    const double moment =
        link.inertia * alpha[i] + n_next + cross2(r_com, f_inertial) + cross2(r_link, f_next);
    tau[i] = moment;
    f_next = f;
    n_next = moment;
  }
}

}  // namespace

void inverse_dynamics(const ArmModel& model, ArmData& data, const JointVec& theta_ddot,
                      bool with_gravity, JointVec& tau) {
  const int n = data.n;
  JointVec alpha(n);
  // Gravity enters as an upward acceleration of the base.
  Vec2 a_joint = with_gravity ? Vec2(-model.gravity) : Vec2::Zero();
  double acc = 0.0;
  for (int i = 0; i < n; ++i) {
    acc += theta_ddot[i];
    alpha[i] = acc;
    const double omega = data.abs_rate[i];
    const Vec2 base = data.joints.col(i);
    const Vec2 r_com = data.coms.col(i) - base;
    const Vec2 r_link = data.joints.col(i + 1) - base;
    data.scratch_acc.col(i) = a_joint + acc * perp(r_com) - omega * omega * r_com;
    a_joint += acc * perp(r_link) - omega * omega * r_link;
  }
  tau.resize(n);
  newton_euler_backward(model, data, alpha, tau);
}

void dynamics(const ArmModel& model, ArmData& data) {
  const int n = data.n;
  // N(θ, θ̇) = inverse dynamics at θ̈ = 0, with gravity.
  inverse_dynamics(model, data, JointVec::Zero(n), true, data.bias);

  // Composite rigid body: links i..n-1 lumped into one body of mass m_c,
  // centre c_c and centroidal inertia i_c. For j ≤ i,
  //   M_ij = i_c + m_c (c_c − p_i)·(c_c − p_j).
  double m_c = 0.0;
  double i_c = 0.0;
  Vec2 c_c = Vec2::Zero();
  for (int i = n - 1; i >= 0; --i) {
    const Link& link = model.links[i];
    const Vec2 c_link = data.coms.col(i);
    const double m_new = m_c + link.mass;
    const Vec2 c_new = (m_c * c_c + link.mass * c_link) / m_new;
    i_c = i_c + m_c * (c_c - c_new).squaredNorm() + link.inertia +
          link.mass * (c_link - c_new).squaredNorm();
    m_c = m_new;
    c_c = c_new;
    const Vec2 d_i = c_c - data.joints.col(i);
    for (int j = 0; j <= i; ++j) {
      const double value = i_c + m_c * d_i.dot(c_c - data.joints.col(j));
      data.mass(i, j) = value;
      data.mass(j, i) = value;
    }
  }
  data.mass_factor.compute(data.mass);
}

void compute_all(const ArmModel& model, ArmData& data, const JointVec& theta,
                 const JointVec& theta_dot) {
  kinematics(model, data, theta);
  velocities(model, data, theta_dot);
  dynamics(model, data);
}

void forward_dynamics(const ArmData& data, const JointVec& tau, JointVec& theta_ddot) {
  theta_ddot = tau - data.bias;
  data.mass_factor.solve_in_place(theta_ddot);
}

Vec2 tip_position(const ArmModel& model, const JointVec& theta) {
  double phi = 0.0;
  Vec2 x = Vec2::Zero();
  for (int i = 0; i < model.dof(); ++i) {
    phi += theta[i];
    x += model.links[i].length * Vec2(std::cos(phi), std::sin(phi));
  }
  return x;
}

double jacobian_sigma_min(const TaskJointMat& jacobian) {
  const Mat2 g = jacobian * jacobian.transpose();
  const double mean = 0.5 * (g(0, 0) + g(1, 1));
  const double half_diff = 0.5 * (g(0, 0) - g(1, 1));
  const double lambda_max = mean + std::sqrt(half_diff * half_diff + g(0, 1) * g(0, 1));
  if (!(lambda_max > 0.0)) return 0.0;
  // det / λ_max instead of mean − root: no cancellation near a singularity.
  const double det = g(0, 0) * g(1, 1) - g(0, 1) * g(0, 1);
  return std::sqrt(std::max(det / lambda_max, 0.0));
}

}  // namespace impactsim::core
