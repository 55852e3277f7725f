// The benchmark's peer: DART 6.12 (Debian's libdart-dev), an optional
// benchmark dependency, never a runtime one. BM_DartPeer/n is what a
// control period of ours needs from a dynamics library — M, N, the tip's J
// and one forward dynamics — for the same n-link chain as
// BM_ControlStepDof/n (n rods, 3 m and 30 kg in all, no gravity).
// scripts/benchmarks.sh prints the ratio of the two, measured in one run.
#include <benchmark/benchmark.h>

#include <dart/dynamics/BodyNode.hpp>
#include <dart/dynamics/RevoluteJoint.hpp>
#include <dart/dynamics/Skeleton.hpp>

#include "impactsim/core/arm.hpp"

namespace {

using namespace impactsim::core;
namespace dd = dart::dynamics;

// The chain of `arm` in DART: revolute joints about z, each link along its
// body's x axis, its centre of mass and inertia about z as ours.
dd::SkeletonPtr dart_chain(const ArmModel& arm) {
  dd::SkeletonPtr skel = dd::Skeleton::create("arm");
  skel->setGravity(Eigen::Vector3d::Zero());
  dd::BodyNode* parent = nullptr;
  double parent_length = 0.0;
  for (const Link& link : arm.links) {
    auto [joint, body] = skel->createJointAndBodyNodePair<dd::RevoluteJoint>(parent);
    joint->setAxis(Eigen::Vector3d::UnitZ());
    Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
    t.translation() = Eigen::Vector3d(parent_length, 0.0, 0.0);
    joint->setTransformFromParentBodyNode(t);
    body->setMass(link.mass);
    body->setLocalCOM(Eigen::Vector3d(link.com, 0.0, 0.0));
    body->setMomentOfInertia(link.inertia, link.inertia, link.inertia);
    parent = body;
    parent_length = link.length;
  }
  return skel;
}

void dart_peer(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  ArmModel arm;
  arm.links.assign(n, Link::rod(3.0 / n, 30.0 / n));
  const dd::SkeletonPtr skel = dart_chain(arm);
  dd::BodyNode* tip_body = skel->getBodyNode(n - 1);
  const Eigen::Vector3d tip_offset(arm.links.back().length, 0.0, 0.0);
  Eigen::VectorXd q = Eigen::VectorXd::Constant(n, 2.0 / n), qd = Eigen::VectorXd::Constant(n, 0.1),
                  tau = Eigen::VectorXd::Constant(n, 1.0);
  q[0] = 1.5;

  // The peer is checked before it is timed: its M and N are ours.
  {
    ArmData data(arm);
    compute_all(arm, data, JointVec(q), JointVec(qd));
    skel->setPositions(q);
    skel->setVelocities(qd);
    const double dm = (skel->getMassMatrix() - Eigen::MatrixXd(data.mass)).norm();
    const double dn = (skel->getCoriolisAndGravityForces() - Eigen::VectorXd(data.bias)).norm();
    if (!(dm < 1e-9 * (1.0 + data.mass.norm()) && dn < 1e-9 * (1.0 + data.bias.norm()))) {
      state.SkipWithError("DART's chain is not ours: M or N differs");
      return;
    }
  }
  double s = 0.0;
  for (auto _ : state) {
    q[1] += 1e-9;  // a new state every time: nothing is served from DART's caches
    skel->setPositions(q);
    skel->setVelocities(qd);
    benchmark::DoNotOptimize(skel->getMassMatrix().data());
    benchmark::DoNotOptimize(skel->getCoriolisAndGravityForces().data());
    benchmark::DoNotOptimize(skel->getLinearJacobian(tip_body, tip_offset).data());
    skel->setForces(tau);
    skel->computeForwardDynamics();
    s += skel->getAccelerations()[0];
  }
  benchmark::DoNotOptimize(s);
}

int register_peer = [] {
  benchmark::RegisterBenchmark("BM_DartPeer", dart_peer)->Arg(3)->Arg(7);
  return 0;
}();

}  // namespace
