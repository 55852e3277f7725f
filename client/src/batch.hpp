// Many runs of one scenario: comparisons of controller variants and sweeps
// over a grid of field values. The runs themselves are core::simulate.
#pragma once

#include <iosfwd>
#include <optional>
#include <string>
#include <vector>

#include "impactsim/schema/grid.hpp"
#include "impactsim/v1/result.pb.h"
#include "impactsim/v1/scenario.pb.h"

namespace impactsim::client {

using schema::Axis;
using schema::grid;
using schema::parse_axis;
// One run of the batch: a label per column and the PATH=VALUE overrides.
using BatchPoint = schema::GridPoint;
// Every --axis spec parsed; false (with the message on `err`) at the first bad one.
bool parse_axes(const std::vector<std::string>& specs, std::vector<Axis>& axes, std::ostream& err);

// One point per variant: a preset name, optionally followed by overrides
// joined with '+', e.g. "proposed+controller.kappa_mode=bounded".
std::vector<BatchPoint> variants(const std::vector<std::string>& specs);
// A CSV field in quotes, its quotes doubled (RFC 4180).
std::string csv_quoted(const std::string& field);
// When the points set controller.preset and the base scenario sets some of
// the fields a preset decides explicitly, says on `err` that those fields
// override every point's preset.
void note_preset_overrides(const v1::Scenario& base, const std::vector<BatchPoint>& points,
                           std::ostream& err);

struct BatchRow {
  std::vector<std::string> labels;
  bool valid = false;
  std::string error;  // the validation problems when !valid
  v1::Summary summary;
};

// Runs every point in-process on `threads` threads (0: all cores).
std::vector<BatchRow> run_local(const v1::Scenario& base, const std::vector<BatchPoint>& points,
                                int threads = 0);

// The batch's baseline: the row of a comparison whose variant is exactly
// "baseline" (the last such), or null. Found once per table: looked for
// at every row, a 1000-point sweep's table spent 10 ms in it.
const BatchRow* baseline_row(const std::vector<BatchRow>& rows);

// The share of the achievable impulse reduction `row` reached,
// (F_baseline − F)/(F_baseline − F_floor), against `baseline`
// (baseline_row). nullopt without a baseline, without an impact in either,
// without a floor, or when the baseline is at the floor already.
std::optional<double> share_of_reduction(const BatchRow* baseline, const BatchRow& row);

// The paper-style table: labels, end reason, impact time, H, impulse, the
// impulse floor and the share of the reduction to it, peak |τ| per joint,
// torque-limit exceedances. Aligned, with units.
void print_table(const std::vector<std::string>& label_names, const std::vector<BatchRow>& rows,
                 std::ostream& out);
void write_csv(const std::vector<std::string>& label_names, const std::vector<BatchRow>& rows,
               std::ostream& out);

}  // namespace impactsim::client
