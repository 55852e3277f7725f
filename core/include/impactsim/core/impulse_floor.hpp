// The impulse floor: the smallest impulse any configuration of the arm could
// meet the wall with, for the scenario's planned path (issue 16, part 1).
//
// With the task trajectory fixed, the tip's velocity where the planned path
// meets the wall is fixed, so Walker's impulse F = (1+e)·vn / H(θ) (eq. 27)
// is smallest where H(θ) = nᵀJM⁻¹Jᵀn (eq. 28) is largest over the arm's
// self-motion manifold {θ : x(θ) = contact point}. No controller that tracks
// the path can do better; (F_baseline − F)/(F_baseline − F_floor) is the
// share of the achievable reduction a controller reached.
//
// The manifold is parametrised by the absolute angles of links 3..n (n − 2
// of them); links 1 and 2 then reach the remaining wrist point in closed form
// (two elbow branches). For n ≤ 4 it is scanned densely on both branches and
// every local maximum of the scan is refined (BFGS on the parameters, then
// Newton's method on the KKT conditions; to a bound by bisection): the
// maximum is global to the scan's resolution (certified = true). For n > 4
// the refinement starts from seeded pseudo-random points (multistart): a
// local maximum, not certified.
#pragma once

#include <cstdint>
#include <optional>

#include <vector>

#include "impactsim/core/arm.hpp"
#include "impactsim/core/impact.hpp"

namespace impactsim::core {

struct PlannedPath;  // run_health.hpp

struct Scenario;

// The scan: per elbow branch, kFloorScan3 points for n = 3 and
// kFloorScan4 × kFloorScan4 for n = 4; kFloorStarts multistart points per
// branch for n > 4. The refinement stops when the projected gradient
// ‖(I − J⁺J)∇H‖ is below kFloorTolerance (1/kg per rad).
inline constexpr int kFloorScan3 = 720;
inline constexpr int kFloorScan4 = 120;
inline constexpr int kFloorStarts = 48;
inline constexpr double kFloorTolerance = 1.0e-10;

// The largest H on the self-motion manifold through `point`.
struct ManifoldMaximum {
  double h = 0.0;
  // The pose: relative angles in (−π, π], or shifted by whole turns into a
  // joint's angle limits where it has them (poses outside them are not on
  // the manifold searched).
  JointVec theta;
  bool certified = false;  // global to the scan's resolution (n ≤ 4; n = 4 not on a bound)
  // The maximum lies on a bound: a joint touches a wall, or is at its angle
  // limit (located by bisection to ~1e-15 rad along the ascent); `gradient`
  // is then the manifold's, not zero.
  bool on_bound = false;
  int evaluations = 0;     // H evaluations spent
  double resolution = 0.0; // rad between scan points; 0 for multistart
  double gradient = 0.0;   // ‖(I − J⁺J)∇H‖ at the pose
};
// Poses with a joint other than the base behind one of `walls` are not on
// the manifold searched (an elbow through a wall is no way to meet it).
// nullopt if no configuration puts the tip at `point` (out of reach, or only
// through a wall).
std::optional<ManifoldMaximum> max_h_on_manifold(const ArmModel& arm, const Vec2& point, const Vec2& normal,
                                                 const std::vector<Wall>& walls = {});
// max_h_on_manifold's lookups that found their answer cached, since the
// start (for the tests: a hit and an equal recomputation look alike).
std::uint64_t max_h_cache_hits();

struct ImpulseFloor {
  int wall = -1;              // the wall the planned path meets first
  double time = 0.0;          // when, s
  Vec2 contact = Vec2::Zero();   // where, m
  Vec2 velocity = Vec2::Zero();  // the planned tip velocity there, ẋ_d, m/s
  double normal_speed = 0.0;     // −ẋ_d·n, m/s
  ManifoldMaximum maximum;
  double impulse = 0.0;       // (1+e)·normal_speed / maximum.h, N·s
};

// The floor of a scenario: nullopt when the planned path meets no wall, meets
// it without approaching it, or meets it out of the arm's reach. Every wall
// of the scenario bounds the poses (max_h_on_manifold). Cached per
// arm, contact point and normal (a sweep over controller settings computes
// it once); thread-safe.
std::optional<ImpulseFloor> impulse_floor(const Scenario& scenario);
// The same from the scenario's planned path (plan_path), computed already
// (a plan with another number of walls is not used: the path is sampled
// again).
std::optional<ImpulseFloor> impulse_floor(const Scenario& scenario, const PlannedPath& plan);

// (F_baseline − F)/(F_baseline − F_floor): 0 at the baseline, 1 at the floor;
// nullopt when the baseline is at the floor already (nothing to reduce).
std::optional<double> share_of_reduction(double baseline_impulse, double impulse, double floor_impulse);

}  // namespace impactsim::core
