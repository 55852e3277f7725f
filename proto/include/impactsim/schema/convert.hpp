// proto ⇄ core: the one place where a scenario's defaults are applied and
// its file-level rules checked, so that a scenario means the same thing in
// the CLI, the server and the tests.
#pragma once

#include <vector>

#include "impactsim/core/simulate.hpp"
#include "impactsim/v1/result.pb.h"
#include "impactsim/v1/scenario.pb.h"

namespace impactsim::schema {

using Issue = core::ValidationIssue;

// Applies the documented defaults, checks the proto-level rules and then
// core::validate(). Returns every problem; `out` is usable only if empty.
std::vector<Issue> to_core(const v1::Scenario& in, core::Scenario& out);

// A fully specified scenario: every default written out.
v1::Scenario to_proto(const core::Scenario& in);

// `sample_every` thins the stored samples further (1: all of them).
void to_proto(const core::Result& in, const std::string& scenario_name, v1::Result& out,
              bool include_samples = true, int sample_every = 1);
void to_proto(const core::Summary& in, int dof, v1::Summary& out);
void to_proto(const core::ImpactEvent& in, v1::ImpactEvent& out);
void to_proto(const core::Sample& in, v1::Sample& out);

// The samples (every k-th, the last always) as columns.
void to_columns(const core::SampleTable& in, int sample_every, v1::SampleColumns& out);
// Every k-th row of `in` and its last.
void thin(const v1::SampleColumns& in, int every, v1::SampleColumns& out);
// Rows [begin, end) of `in` as a batch of their own.
void slice(const v1::SampleColumns& in, int begin, int end, v1::SampleColumns& out);
int rows(const v1::SampleColumns& columns);
// Appends the rows as Sample messages (for JSON and CSV).
void append_samples(const v1::SampleColumns& in, v1::Result& out);

// Checks a state query against the scenario's arm and fills the defaults
// (x_desired = tip, ẋ_desired = Jθ̇, ẍ_desired = 0). `path` prefixes issues.
std::vector<Issue> to_core(const v1::StateQuery& in, const core::Scenario& scenario,
                           core::StateQuery& out, const std::string& path = "");
void to_proto(const core::StateEvaluation& in, v1::StateEvaluation& out);

// Reads a scenario file, applies "PATH=VALUE" overrides in order, and
// converts it (impactctl and tests).
std::vector<Issue> load_scenario(const std::string& path, v1::Scenario& proto,
                                 core::Scenario& scenario,
                                 const std::vector<std::string>& overrides = {});

}  // namespace impactsim::schema
