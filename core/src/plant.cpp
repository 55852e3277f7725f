#include "impactsim/core/plant.hpp"

#include "impactsim/core/rk4.hpp"

namespace impactsim::core {

namespace {

// One size, compile-time (2…7) or Eigen::Dynamic. The fixed sizes copy the
// state in and the results out: n and n² doubles, a few ns at these sizes.
template <int N>
class SizedPlant final : public Plant {
 public:
  explicit SizedPlant(const ArmModel& model) : model_(model), data_(model) {}

  void compute_all(const JointVec& theta, const JointVec& theta_dot, ArmData& data) override {
    if constexpr (N == Eigen::Dynamic) {
      core::compute_all(model_, data, theta, theta_dot);
    } else {
      th_ = theta;
      thd_ = theta_dot;
      core::compute_all(model_, data_, th_, thd_);
      data.assign(data_);
    }
  }

  void rk4(const JointVec& theta, const JointVec& theta_dot, const JointVec& a0, const JointVec& tau,
           double h, JointVec& theta_out, JointVec& theta_dot_out) override {
    th_ = theta;
    thd_ = theta_dot;
    acc_ = a0;
    tau_ = tau;
    rk4_step(
        th_, thd_, acc_, h,
        [this](const Vec& th, const Vec& thd, double, Vec& acc) {
          core::stage_dynamics(model_, data_, th, thd);
          core::forward_dynamics(data_, tau_, acc);
        },
        th_out_, thd_out_);
    theta_out = th_out_;
    theta_dot_out = thd_out_;
  }

  void forward_dynamics(const ArmData& data, const JointVec& tau, JointVec& theta_ddot) override {
    if constexpr (N == Eigen::Dynamic) {
      core::forward_dynamics(data, tau, theta_ddot);
    } else {
      // As core::forward_dynamics, with the solve's loops unrolled.
      for (int i = 0; i < N; ++i) acc_[i] = tau[i] - data.bias[i];
      data.mass_factor.template solve_sized<N>(acc_);
      theta_ddot = acc_;
    }
  }

  Vec2 tip(const JointVec& theta) const override { return sized_tip_position<N>(model_, theta); }

  bool fixed_size() const override { return N != Eigen::Dynamic; }

 private:
  using Vec = typename ArmSizes<N>::Vec;
  const ArmModel& model_;
  ArmDataT<N> data_;
  Vec th_ = Vec::Zero(data_.n), thd_ = Vec::Zero(data_.n), tau_ = Vec::Zero(data_.n),
      acc_ = Vec::Zero(data_.n), th_out_ = Vec::Zero(data_.n), thd_out_ = Vec::Zero(data_.n);
};

template <int N>
std::unique_ptr<Plant> fixed_or_generic(const ArmModel& model) {
  if constexpr (N > kMaxFixedJoints) {
    return std::make_unique<SizedPlant<Eigen::Dynamic>>(model);
  } else {
    if (model.dof() == N) return std::make_unique<SizedPlant<N>>(model);
    return fixed_or_generic<N + 1>(model);
  }
}

}  // namespace

std::unique_ptr<Plant> Plant::make(const ArmModel& model, DynamicsPath path) {
  if (path == DynamicsPath::generic) return std::make_unique<SizedPlant<Eigen::Dynamic>>(model);
  return fixed_or_generic<kMinFixedJoints>(model);
}

}  // namespace impactsim::core
