// proto ⇄ core: the one place where a scenario's defaults are applied and
// its file-level rules checked, so that a scenario means the same thing in
// the CLI, the server and the tests.
#pragma once

#include <vector>

#include "impactsim/core/evaluate_state.hpp"
#include "impactsim/core/preset.hpp"
#include "impactsim/core/result.hpp"
#include "impactsim/core/scenario.hpp"
#include "impactsim/core/validation.hpp"
#include "impactsim/v1/result.pb.h"
#include "impactsim/v1/scenario.pb.h"

namespace impactsim::schema {

using Issue = core::ValidationIssue;

// stream.publish_every when a scenario leaves it out (every k-th recorded
// sample is published live).
inline constexpr int kDefaultPublishEvery = 10;

// Applies the documented defaults, checks the proto-level rules and then
// core::validate(). Returns every problem; `out` is usable only if empty.
std::vector<Issue> to_core(const v1::Scenario& in, core::Scenario& out);

// The scenario with every default written out, but for the fields the preset
// decides: the preset that decides most of them is named, and those of its
// fields where `in` differs from it are written explicitly. So
// to_core(to_proto(s)) == s, and a file written from it and given another
// preset runs that preset.
v1::Scenario to_proto(const core::Scenario& in);
// The same, with the controller written against `preset` (the one the
// scenario's file named) rather than the one that decides most of it: the
// same runs, under the name its file gave it.
v1::Scenario to_proto(const core::Scenario& in, core::Preset preset);

// The fields a preset decides (core::preset_fields()) of `config`, written
// explicitly into `out`; with `unless_as_in`, only those that differ from it.
void write_preset_fields(const core::ControllerConfig& config,
                         const core::ControllerConfig* unless_as_in, v1::Controller& out);

// The fields of core::preset_fields() that `controller` sets explicitly.
std::vector<std::string> explicit_preset_fields(const v1::Controller& controller);

// Term i of core's list is v1::Term value i + 1; presets likewise.
v1::Term to_proto(core::Term term);
v1::Preset to_proto(core::Preset preset);
core::Preset to_core(v1::Preset preset);  // unspecified: proposed
// A repeated Term field (e.g. Sample.terms_added) as a set; unknown values are ignored.
core::TermSet term_set(const google::protobuf::RepeatedField<int>& terms);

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
// The rows of thin(in, every) without building it: how many, and rows
// [begin, end) of them as a batch (first_index = begin), each copied from
// `in` (a reader of a shared result holds one batch, not a thinned copy).
int thinned_rows(const v1::SampleColumns& in, int every);
void thinned_slice(const v1::SampleColumns& in, int every, int begin, int end, v1::SampleColumns& out);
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
