#include "impactsim/core/arm.hpp"

#include "impactsim/core/chain_dynamics.hpp"
#include "impactsim/core/sincos.hpp"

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

template <int N>
ArmDataT<N>::ArmDataT(const ArmModel& model)
    : n(model.dof()),
      abs_angle(Vec::Zero(n)),
      joints(Points::Zero(2, n + 1)),
      axes(Task::Zero(2, n)),
      coms(Task::Zero(2, n)),
      jacobian(Task::Zero(2, n)),
      abs_rate(Vec::Zero(n)),
      mass(Mat::Identity(n, n)),
      bias(Vec::Zero(n)),
      mass_factor(n),
      scratch_acc(Task::Zero(2, n)) {
  // The axes of the angles it starts at (every φ_i = 0): a consistent
  // reference for the *_near functions even before it is computed.
  axes.row(0).setOnes();
}

template <int N>
template <int M>
void ArmDataT<N>::assign(const ArmDataT<M>& o) {
  n = o.n;
  copy_sized(abs_angle, o.abs_angle);
  copy_sized(joints, o.joints);
  copy_sized(axes, o.axes);
  copy_sized(coms, o.coms);
  copy_sized(jacobian, o.jacobian);
  copy_sized(abs_rate, o.abs_rate);
  jdot_qdot = o.jdot_qdot;
  copy_sized(mass, o.mass);
  copy_sized(bias, o.bias);
  mass_factor.assign(o.mass_factor);
  scratch_acc.resize(2, n);  // scratch: written before it is read
}

namespace {

// The loops' bound: a compile-time constant on the fixed-size path.
template <int N>
int size_of(const ArmDataT<N>& data) {
  return N == Eigen::Dynamic ? data.n : N;
}

// Joint and centre-of-mass positions from each link's unit vector, set
// by `axis(i, φ_i, u)` (the first half of kinematics()).
template <int N, typename Axis>
void positions_by(const ArmModel& model, ArmDataT<N>& data, const typename ArmSizes<N>::Vec& theta,
                  Axis&& axis) {
  const int n = size_of(data);
  double phi = 0.0;
  data.joints.col(0).setZero();
  for (int i = 0; i < n; ++i) {
    phi += theta[i];
    data.abs_angle[i] = phi;
    Vec2 u;
    axis(i, phi, u);
    data.axes.col(i) = u;
    const Vec2 base = data.joints.col(i);
    data.coms.col(i) = base + model.links[i].com * u;
    data.joints.col(i + 1) = base + model.links[i].length * u;
  }
}

template <int N>
void positions(const ArmModel& model, ArmDataT<N>& data, const typename ArmSizes<N>::Vec& theta) {
  positions_by(model, data, theta, [](int, double phi, Vec2& u) { sin_cos(phi, u.y(), u.x()); });
}

}  // namespace

namespace {

// eq. 2: column j of J is ẑ × (tip − p_j), the tip velocity per unit θ̇_j.
template <int N>
void jacobian_from_positions(ArmDataT<N>& data) {
  const int n = size_of(data);
  const Vec2 tip = data.joints.col(n);
  for (int j = 0; j < n; ++j) data.jacobian.col(j) = perp(tip - data.joints.col(j));
}

// positions() with each sine and cosine rotated from `near`'s. Given
// `data` itself (whose link i's angle is written before its axis is read)
// or a workspace of another arm size: positions().
template <int N>
void positions_near(const ArmModel& model, ArmDataT<N>& data, const typename ArmSizes<N>::Vec& theta,
                    const ArmDataT<N>& near) {
  if (&data == &near || near.n != data.n) {
    positions(model, data, theta);
    return;
  }
  positions_by(model, data, theta, [&near](int i, double phi, Vec2& u) {
    sin_cos_near(phi, near.abs_angle[i], near.axes(1, i), near.axes(0, i), u.y(), u.x());
  });
}

}  // namespace

template <int N>
void kinematics(const ArmModel& model, ArmDataT<N>& data, const typename ArmSizes<N>::Vec& theta) {
  positions(model, data, theta);
  jacobian_from_positions(data);
}

template <int N>
void velocities(const ArmModel& model, ArmDataT<N>& data,
                const typename ArmSizes<N>::Vec& theta_dot) {
  (void)model;
  const int n = size_of(data);
  double omega = 0.0;
  Vec2 jdot_qdot = Vec2::Zero();
  for (int i = 0; i < n; ++i) {
    omega += theta_dot[i];
    data.abs_rate[i] = omega;
    // Tip acceleration with θ̈ = 0 is the sum of centripetal terms.
    jdot_qdot -= omega * omega * (data.joints.col(i + 1) - data.joints.col(i));
  }
  data.jdot_qdot = jdot_qdot;
}

namespace {

// Backward Newton-Euler pass given each link's angular acceleration (α) and
// centre-of-mass linear acceleration (data.scratch_acc).
template <int N>
void newton_euler_backward(const ArmModel& model, ArmDataT<N>& data,
                           const typename ArmSizes<N>::Vec& alpha, typename ArmSizes<N>::Vec& tau) {
  // Force and moment that link i exerts on link i+1 through joint i+1.
  Vec2 f_next = Vec2::Zero();
  double n_next = 0.0;
  for (int i = size_of(data) - 1; i >= 0; --i) {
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

template <int N>
void inverse_dynamics(const ArmModel& model, ArmDataT<N>& data,
                      const typename ArmSizes<N>::Vec& theta_ddot, bool with_gravity,
                      typename ArmSizes<N>::Vec& tau) {
  const int n = size_of(data);
  typename ArmSizes<N>::Vec alpha(n);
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

template <int N>
void dynamics(const ArmModel& model, ArmDataT<N>& data) {
  using Vec = typename ArmSizes<N>::Vec;
  using Mat = typename ArmSizes<N>::Mat;
  const int n = size_of(data);
  // Lagrange's equations in the absolute angles φ (chain_dynamics.hpp has
  // the derivation): M_φ,kl = D_kl cos(φ_k − φ_l) and the generalized force
  // f_k = h_k + g_k = Σ_l D_kl sin(φ_k − φ_l) ω_l² + e_k (g_x sin φ_k − g_y cos φ_k),
  // with e_k = m_k c_k + m_{>k} ℓ_k, D_kk = I_k + m_k c_k² + m_{>k} ℓ_k² and
  // D_kl = ℓ_k e_l (k < l). In the joint angles θ = T⁻¹φ (T lower
  // triangular ones): M = Tᵀ M_φ T, the sums of M_φ over k ≥ i, l ≥ j, and
  // N = Tᵀ f, the sums of f over k ≥ i. No recursion and no division; the
  // diagonal of M_φ is a sum of non-negative parts. (N at θ̈ = 0 is the
  // recursive Newton-Euler's, inverse_dynamics, to 1e-12: arm_test; M is
  // the Lagrangian's and DART's.)
  Mat m_phi(n, n);
  Vec length(n), moment(n), diagonal(n), force(n), rate_sq(n);
  chain_constants<N>(model, n, length, moment, diagonal);
  for (int k = 0; k < n; ++k) {
    m_phi(k, k) = diagonal[k];
    rate_sq[k] = data.abs_rate[k] * data.abs_rate[k];
  }
  chain_terms<N>(n, length, moment, model.gravity, model.gravity != Vec2::Zero(), data.axes, rate_sq, m_phi, force);
  // M's lower triangle (mirrored): M_ij = Σ_k≥i R_kj, R_kj = Σ_l≥j M_φ,kl.
  // R in place of M_φ's lower triangle, row by row from its right end (the
  // entries right of the diagonal read as their mirror images below it,
  // in rows not yet replaced).
  for (int k = 0; k < n; ++k) {
    double r = 0.0;
    for (int l = n - 1; l > k; --l) r += m_phi(l, k);
    for (int j = k; j >= 0; --j) {
      r += m_phi(k, j);
      m_phi(k, j) = r;
    }
  }
  double bias = 0.0;
  for (int i = n - 1; i >= 0; --i) {
    bias += force[i];
    data.bias[i] = bias;
    for (int j = 0; j <= i; ++j) {
      const double value = (i + 1 < n ? data.mass(i + 1, j) : 0.0) + m_phi(i, j);
      data.mass(i, j) = value;
      data.mass(j, i) = value;
    }
  }
  data.mass_factor.compute(data.mass);
}

template <int N>
void compute_all(const ArmModel& model, ArmDataT<N>& data, const typename ArmSizes<N>::Vec& theta,
                 const typename ArmSizes<N>::Vec& theta_dot) {
  kinematics(model, data, theta);
  velocities(model, data, theta_dot);
  dynamics(model, data);
}

template <int N>
void compute_all_near(const ArmModel& model, ArmDataT<N>& data, const typename ArmSizes<N>::Vec& theta,
                      const typename ArmSizes<N>::Vec& theta_dot, const ArmDataT<N>& near) {
  positions_near(model, data, theta, near);
  jacobian_from_positions(data);
  velocities(model, data, theta_dot);
  dynamics(model, data);
}

template <int N>
void forward_dynamics(const ArmDataT<N>& data, const typename ArmSizes<N>::Vec& tau,
                      typename ArmSizes<N>::Vec& theta_ddot) {
  theta_ddot = tau - data.bias;
  data.mass_factor.solve_in_place(theta_ddot);
}

Vec2 tip_position(const ArmModel& model, const JointVec& theta) {
  return sized_tip_position<Eigen::Dynamic>(model, theta);
}

template <int N>
Vec2 sized_tip_position(const ArmModel& model, const JointVec& theta) {
  const int n = N == Eigen::Dynamic ? model.dof() : N;
  double phi = 0.0;
  Vec2 x = Vec2::Zero();
  for (int i = 0; i < n; ++i) {
    phi += theta[i];
    Vec2 u;
    sin_cos(phi, u.y(), u.x());
    x += model.links[i].length * u;
  }
  return x;
}

double sigma_min_of_gram(const Mat2& g) {
  const double mean = 0.5 * (g(0, 0) + g(1, 1));
  const double half_diff = 0.5 * (g(0, 0) - g(1, 1));
  const double lambda_max = mean + std::sqrt(half_diff * half_diff + g(0, 1) * g(0, 1));
  if (!(lambda_max > 0.0)) return 0.0;
  // det / λ_max instead of mean − root: no cancellation near a singularity.
  const double det = g(0, 0) * g(1, 1) - g(0, 1) * g(0, 1);
  return std::sqrt(std::max(det / lambda_max, 0.0));
}

// The generic workspace and the fixed sizes of the plant's fast path.
#define IMPACTSIM_ARM_SIZE(N)                                                                      \
  template struct ArmDataT<N>;                                                                     \
  template void ArmData::assign<N>(const ArmDataT<N>&);                                            \
  template void kinematics<N>(const ArmModel&, ArmDataT<N>&, const ArmSizes<N>::Vec&);             \
  template void velocities<N>(const ArmModel&, ArmDataT<N>&, const ArmSizes<N>::Vec&);             \
  template void dynamics<N>(const ArmModel&, ArmDataT<N>&);                                        \
  template void compute_all<N>(const ArmModel&, ArmDataT<N>&, const ArmSizes<N>::Vec&,             \
                               const ArmSizes<N>::Vec&);                                           \
  template void compute_all_near<N>(const ArmModel&, ArmDataT<N>&, const ArmSizes<N>::Vec&,        \
                                    const ArmSizes<N>::Vec&, const ArmDataT<N>&);                  \
  template void inverse_dynamics<N>(const ArmModel&, ArmDataT<N>&, const ArmSizes<N>::Vec&, bool, \
                                    ArmSizes<N>::Vec&);                                            \
  template void forward_dynamics<N>(const ArmDataT<N>&, const ArmSizes<N>::Vec&, ArmSizes<N>::Vec&); \
  template Vec2 sized_tip_position<N>(const ArmModel&, const JointVec&);
IMPACTSIM_FOR_EACH_ARM_SIZE(IMPACTSIM_ARM_SIZE)
#undef IMPACTSIM_ARM_SIZE
// The fixed sizes from the generic workspace (the fixed-size controller's copy).
#define IMPACTSIM_ARM_FROM_GENERIC(N) template void ArmDataT<N>::assign<Eigen::Dynamic>(const ArmData&);
IMPACTSIM_ARM_FROM_GENERIC(2)
IMPACTSIM_ARM_FROM_GENERIC(3)
IMPACTSIM_ARM_FROM_GENERIC(4)
IMPACTSIM_ARM_FROM_GENERIC(5)
IMPACTSIM_ARM_FROM_GENERIC(6)
IMPACTSIM_ARM_FROM_GENERIC(7)
#undef IMPACTSIM_ARM_FROM_GENERIC
static_assert(kMinFixedJoints == 2 && kMaxFixedJoints == 7, "instantiate every fixed size above");

}  // namespace impactsim::core
