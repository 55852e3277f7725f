// The torque QP's solvers beside packaged ones: NLopt 2.7's SLSQP, CCSAQ and
// MMA (Debian's
// libnlopt-cxx-dev), an optional benchmark dependency, never a runtime one.
// The two QPs of the qp and robust presets' torque QP (controller.cpp), built
// as the controller builds them at states of the paper arm and of a 7-link
// chain:
//   - the null-space projection  min ½‖z − z0‖²  s.t. −τL ≤ τm + M Z z ≤ τL;
//   - the box QP  min ½(τ − τm)ᵀ M⁻¹(w JᵀJ + I)M⁻¹(τ − τm)  s.t. ±τL.
// Each benchmark solves one problem of a set of 64 per iteration and reports
// the heap allocations per solve (counted by interposing malloc) and how
// many of the 64 the solver gets right: the same point as ours, within the
// limits. Ours are primal active-set methods (box_qp.hpp).
#include <benchmark/benchmark.h>

#include <nlopt.hpp>

#include <Eigen/QR>
#include <algorithm>
#include <atomic>
#include <cstdlib>
#include <random>
#include <string>
#include <vector>

#include "impactsim/core/arm.hpp"
#include "impactsim/core/box_qp.hpp"
#include "impactsim/core/controller_config.hpp"

extern "C" void* __libc_malloc(std::size_t);
static std::atomic<bool> g_counting{false};
static std::atomic<long> g_mallocs{0};
extern "C" void* malloc(std::size_t size) {
  if (g_counting.load(std::memory_order_relaxed)) g_mallocs.fetch_add(1, std::memory_order_relaxed);
  return __libc_malloc(size);
}

namespace {

using namespace impactsim::core;

struct Projection {
  ConstraintMat a;
  ConstraintVec b;
  JointVec z0, start;
};

struct Box {
  JointMat g;
  JointVec r, lo, hi;
};

ArmModel chain(int n) {
  ArmModel arm;
  if (n == 3) return ArmModel::paper();
  arm.links.assign(n, Link::rod(3.0 / n, 30.0 / n));
  return arm;
}

// 64 problems of each kind at random states; the limits are such that the
// constraints bind (the task's torque within 80 % of τL, the null-space
// target far outside; the box problem's τm 1.5–3× over).
void problems(int n, std::vector<Projection>& projections, std::vector<Box>& boxes) {
  const ArmModel arm = chain(n);
  ArmData data(arm);
  std::mt19937 rng(42 + n);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const int m = n - 2;
  while (projections.size() < 64) {
    JointVec q(n), qd(n);
    for (int i = 0; i < n; ++i) {
      q[i] = (i == 0 ? 1.5 : 2.0 / n) + 0.5 * u(rng);
      qd[i] = u(rng);
    }
    compute_all(arm, data, q, qd);
    JointMat basis = JointMat::Identity(n, n);
    Eigen::HouseholderQR<JointTaskMat> qr(data.jacobian.transpose());
    qr.householderQ().applyThisOnTheLeft(basis);
    JointVec acc(n);
    for (int i = 0; i < n; ++i) acc[i] = 5.0 * u(rng);
    const JointVec tau_m = data.mass * acc + data.bias;
    const JointVec limit = tau_m.cwiseAbs() / 0.8 + JointVec::Constant(n, 1.0);
    Projection p;
    p.a.resize(2 * n, m);
    p.b.resize(2 * n);
    p.a.topRows(n) = data.mass * basis.rightCols(m);
    p.a.bottomRows(n) = -p.a.topRows(n);
    p.b.head(n) = limit - tau_m;
    p.b.tail(n) = limit + tau_m;
    p.z0 = JointVec(m);
    for (int i = 0; i < m; ++i) p.z0[i] = 200.0 * u(rng);
    p.start = JointVec::Zero(m);
    projections.push_back(p);

    Box b;
    JointMat inv_mass = JointMat::Identity(n, n);
    for (int c = 0; c < n; ++c) {
      JointVec col = inv_mass.col(c);
      data.mass_factor.solve_in_place(col);
      inv_mass.col(c) = col;
    }
    JointMat metric = kQpTaskWeight * data.jacobian.transpose() * data.jacobian;
    metric.diagonal().array() += 1.0;
    b.g = inv_mass * metric * inv_mass;
    b.hi = tau_m.cwiseAbs() / (1.5 + 1.5 * (0.5 + 0.5 * u(rng))) + JointVec::Constant(n, 1.0);
    b.lo = -b.hi;
    b.r = tau_m;
    boxes.push_back(b);
  }
}

// The tolerances of every NLopt solve here: tight, within 500 evaluations.
void configure(nlopt::opt& opt) {
  opt.set_xtol_rel(1e-12);
  opt.set_ftol_rel(1e-14);
  opt.set_maxeval(500);
}

// One solve from x, in place; a round-off stop still leaves NLopt's best
// point in x.
void optimize(nlopt::opt& opt, std::vector<double>& x) {
  double f = 0.0;
  try {
    opt.optimize(x, f);
  } catch (const std::exception&) {
  }
}

// SLSQP on the projection: f = ½‖z − z0‖², c(z) = A z − b ≤ 0. Set up once
// per problem size, as a controller would; a solve is one optimize().
class NloptProjection {
 public:
  NloptProjection(nlopt::algorithm algorithm, int m, int rows)
      : opt_(algorithm, static_cast<unsigned>(m)), z_(static_cast<std::size_t>(m)) {
    opt_.set_min_objective(
        [](unsigned k, const double* z, double* grad, void* data) -> double {
          auto& self = *static_cast<NloptProjection*>(data);
          ++self.evaluations_;
          double f = 0.0;
          for (unsigned i = 0; i < k; ++i) {
            const double e = z[i] - self.p_->z0[i];
            f += 0.5 * e * e;
            if (grad) grad[i] = e;
          }
          return f;
        },
        this);
    opt_.add_inequality_mconstraint(
        [](unsigned rows_, double* c, unsigned k, const double* z, double* grad, void* data) {
          const Projection& pp = *static_cast<NloptProjection*>(data)->p_;
          for (unsigned r = 0; r < rows_; ++r) {
            double s = -pp.b[r];
            for (unsigned j = 0; j < k; ++j) {
              s += pp.a(r, j) * z[j];
              if (grad) grad[r * k + j] = pp.a(r, j);
            }
            c[r] = s;
          }
        },
        this, std::vector<double>(static_cast<std::size_t>(rows), 1e-9));
    configure(opt_);
  }
  const std::vector<double>& solve(const Projection& p) {
    p_ = &p;
    for (std::size_t i = 0; i < z_.size(); ++i) z_[i] = p.start[static_cast<int>(i)];
    optimize(opt_, z_);
    return z_;
  }
  long evaluations_ = 0;

 private:
  nlopt::opt opt_;
  std::vector<double> z_;
  const Projection* p_ = nullptr;
};

// SLSQP on the box QP: the bounds as NLopt's bounds (set per solve).
class NloptBox {
 public:
  NloptBox(nlopt::algorithm algorithm, int n)
      : opt_(algorithm, static_cast<unsigned>(n)),
        x_(static_cast<std::size_t>(n)),
        lo_(static_cast<std::size_t>(n)),
        hi_(static_cast<std::size_t>(n)) {
    opt_.set_min_objective(
        [](unsigned k, const double* x, double* grad, void* data) -> double {
          auto& self = *static_cast<NloptBox*>(data);
          ++self.evaluations_;
          const int nn = static_cast<int>(k);
          JointVec e(nn);
          for (int i = 0; i < nn; ++i) e[i] = x[i] - self.b_->r[i];
          const JointVec ge = self.b_->g * e;
          if (grad)
            for (int i = 0; i < nn; ++i) grad[i] = ge[i];
          return 0.5 * e.dot(ge);
        },
        this);
    configure(opt_);
  }
  const std::vector<double>& solve(const Box& b) {
    b_ = &b;
    for (std::size_t i = 0; i < x_.size(); ++i) {
      const int j = static_cast<int>(i);
      lo_[i] = b.lo[j];
      hi_[i] = b.hi[j];
      x_[i] = std::clamp(b.r[j], b.lo[j], b.hi[j]);
    }
    opt_.set_lower_bounds(lo_);
    opt_.set_upper_bounds(hi_);
    optimize(opt_, x_);
    return x_;
  }
  long evaluations_ = 0;

 private:
  nlopt::opt opt_;
  std::vector<double> x_, lo_, hi_;
  const Box* b_ = nullptr;
};

JointVec to_vec(const std::vector<double>& v) {
  JointVec out(static_cast<int>(v.size()));
  for (std::size_t i = 0; i < v.size(); ++i) out[static_cast<int>(i)] = v[i];
  return out;
}

// max |a − b| / (1 + max |b|)
double relative_gap(const JointVec& a, const JointVec& b) {
  return (a - b).cwiseAbs().maxCoeff() / (1.0 + b.cwiseAbs().maxCoeff());
}

// Ours, or one of NLopt's gradient-based algorithms that take inequality
// constraints (SLSQP, CCSA with quadratic approximations, MMA).
struct Solver {
  const char* name;
  bool ours;
  nlopt::algorithm algorithm;
};
const Solver kSolvers[] = {{"ours", true, nlopt::LD_SLSQP},
                           {"nlopt_slsqp", false, nlopt::LD_SLSQP},
                           {"nlopt_ccsaq", false, nlopt::LD_CCSAQ},
                           {"nlopt_mma", false, nlopt::LD_MMA}};

// One solve per iteration, of the problems in turn (`solve(problem)`), with
// the heap allocations per solve and, for NLopt, its evaluations per solve.
template <typename Problem, typename Peer, typename Solve>
void time_solves(benchmark::State& state, const std::vector<Problem>& set, Peer& peer, bool ours,
                 Solve&& solve) {
  peer.evaluations_ = 0;
  std::size_t k = 0;
  long solves = 0;
  g_mallocs = 0;
  g_counting = true;
  for (auto _ : state) {
    solve(set[k++ % set.size()]);
    ++solves;
  }
  g_counting = false;
  state.counters["mallocs_per_solve"] = static_cast<double>(g_mallocs.load()) / std::max<long>(1, solves);
  if (!ours) state.counters["evaluations"] = static_cast<double>(peer.evaluations_) / std::max<long>(1, solves);
}

// Counters: the share of the 64 problems on which the solver's point is
// ours to 1e-6 (relative), the share on which it keeps every constraint
// (to 1e-6 N·m), and the heap allocations per solve.
void projection_bench(benchmark::State& state, Solver solver) {
  const int n = static_cast<int>(state.range(0));
  std::vector<Projection> ps;
  std::vector<Box> bs;
  problems(n, ps, bs);
  NloptProjection peer(solver.algorithm, n - 2, 2 * n);
  auto ours = [](const Projection& p) {
    JointVec z = p.start;
    project_onto_polytope(p.a, p.b, p.z0, z);
    return z;
  };
  int agree = 0, feasible = 0;
  for (const Projection& p : ps) {
    const JointVec z = ours(p);
    const JointVec got = solver.ours ? z : to_vec(peer.solve(p));
    if (relative_gap(got, z) < 1e-6) ++agree;
    if ((p.a * got - p.b).maxCoeff() <= 1e-6) ++feasible;
  }
  time_solves(state, ps, peer, solver.ours, [&](const Projection& p) {
    if (solver.ours) {
      benchmark::DoNotOptimize(ours(p).data());
    } else {
      benchmark::DoNotOptimize(peer.solve(p).data());
    }
  });
  state.counters["agree"] = agree / 64.0;
  state.counters["feasible"] = feasible / 64.0;
}

// The bounds always hold (NLopt keeps them); `agree` as above, and
// `excess`: the largest relative excess of the solver's objective over ours.
void box_bench(benchmark::State& state, Solver solver) {
  const int n = static_cast<int>(state.range(0));
  std::vector<Projection> ps;
  std::vector<Box> bs;
  problems(n, ps, bs);
  NloptBox peer(solver.algorithm, n);
  auto ours = [](const Box& b) {
    JointVec x;
    solve_box_qp(b.g, b.r, b.lo, b.hi, x);
    return x;
  };
  int agree = 0;
  double excess = 0.0;
  for (const Box& b : bs) {
    const JointVec x = ours(b);
    const JointVec got = solver.ours ? x : to_vec(peer.solve(b));
    if (relative_gap(got, x) < 1e-6) ++agree;
    auto f = [&](const JointVec& v) { return 0.5 * (v - b.r).dot(b.g * (v - b.r)); };
    excess = std::max(excess, (f(got) - f(x)) / std::max(f(x), 1e-300));
  }
  time_solves(state, bs, peer, solver.ours, [&](const Box& b) {
    if (solver.ours) {
      benchmark::DoNotOptimize(ours(b).data());
    } else {
      benchmark::DoNotOptimize(peer.solve(b).data());
    }
  });
  state.counters["agree"] = agree / 64.0;
  state.counters["excess"] = excess;
}

int register_qp_peer = [] {
  for (const Solver& solver : kSolvers) {
    benchmark::RegisterBenchmark((std::string("BM_QpProjection/") + solver.name).c_str(), projection_bench, solver)
        ->Arg(3)
        ->Arg(7);
    benchmark::RegisterBenchmark((std::string("BM_BoxQp/") + solver.name).c_str(), box_bench, solver)->Arg(3)->Arg(7);
  }
  return 0;
}();

}  // namespace
