// impactctl plot: SVG (and PNG) figures of a run or of a batch of runs,
// drawn by gnuplot from a script this file writes. No physics: the figures
// show what the Result says; only the stick diagram's joint positions are
// recomputed from θ with the scenario's link lengths (forward kinematics).
//
// Why gnuplot: of Debian's candidates, MathGL's libmgl-dev pulls in Qt, wx,
// FLTK, MPI and HDF; cairo would mean placing axes, ticks and legends by
// hand; gnuplot-nox is one small package that writes well-formed SVG and
// PNG (pngcairo) with proper axes and legends. It is driven through a script
// file with inline data blocks, kept beside the figures so that anyone can
// restyle them, rather than through gnuplot-iostream, whose only gain (Boost
// containers streamed to the pipe) would add Boost to the build.
#pragma once

#include <functional>
#include <iosfwd>
#include <string>
#include <vector>

#include "batch.hpp"
#include "impactsim/core/simulate.hpp"
#include "impactsim/v1/result.pb.h"
#include "impactsim/v1/scenario.pb.h"

namespace impactsim::client {

// One file a plot command writes.
struct Figure {
  std::string path;
  std::string what;  // e.g. "arm motion, wall and impact pose"
};

struct PlotStyle {
  std::vector<std::string> formats = {"svg"};  // "svg" and/or "png"
  std::string gnuplot = "gnuplot";             // the program (--gnuplot, IMPACTCTL_GNUPLOT)
  bool log_x = false;                          // batch figures: log scale on the swept axis (--log-x)
};

// The name a run's figures are titled with: the scenario's name, followed
// by its controller preset in parentheses when the name does not already
// say it ("paper-proposed (robust)" for paper-proposed.yaml run with
// --set controller.preset=robust).
std::string variant_name(const v1::Result& result);

// A file name stem without bracket or dot debris: "walls[0].restitution" →
// "walls-0-restitution"; runs of '-' collapse, none at either end.
std::string sanitize_stem(const std::string& name);

// The gnuplot script of a run's figures, written to `stem`-arm.svg,
// `stem`-torque.svg and `stem`-h.svg (and .png): the stick diagram with the
// walls and the impact pose (needs `scenario`; left out without it), the
// joint torques with ±τL, and H(t) above the timeline of the added
// null-space terms. `figures` receives what the script will write.
// `title`: the variant named in the titles (empty: variant_name(result)).
// The torque figure's y range is clipped to a few times the largest τL when
// the peaks are far above it, so that ±τL stay visible; a label then notes
// the off-scale peak.
std::string run_plot_script(const v1::Result& result, const core::Scenario* scenario,
                            const std::string& stem, const PlotStyle& style,
                            std::vector<Figure>& figures, const std::string& title = "");

// The gnuplot script of a batch (sweep or compare): impulse, and peak |τ|,
// against the first label (numeric axis if every value is a number, else
// one tick per value), one series per combination of the other labels; and
// the impulse–peak-torque plane with the Pareto front marked (and the
// impulse floor when the runs share one). Monte Carlo trials (the first
// label "trial") get trials_plot_script's figures instead.
std::string batch_plot_script(const std::vector<std::string>& label_names,
                              const std::vector<BatchRow>& rows, const std::string& stem,
                              const PlotStyle& style, std::vector<Figure>& figures);

// Monte Carlo trials (sweep --random, the first label "trial"): the
// distributions of impulse and peak |τ_i| as histograms, and the plane.
std::string trials_plot_script(const std::vector<std::string>& label_names,
                               const std::vector<BatchRow>& rows, const std::string& stem,
                               const PlotStyle& style, std::vector<Figure>& figures);

// The Pareto front of points (x, y), both to be small: the indices of the
// points no other point dominates (no larger in either, smaller in one), by
// increasing x (of equal points, the first).
std::vector<std::size_t> pareto_front(const std::vector<std::pair<double, double>>& points);

// Writes `script` to `script_path` and runs gnuplot on it. False with the
// reason (gnuplot missing, its error output) in `error`.
bool render(const std::string& script, const std::string& script_path, const PlotStyle& style,
            std::string& error);

// Parses the JSON array `impactctl sweep/compare --json` prints back into
// label names and rows. False with the message in `error`.
bool parse_batch_json(const std::string& text, std::vector<std::string>& label_names,
                      std::vector<BatchRow>& rows, std::string& error);

struct PlotOptions {
  std::string source;                  // JOB id, scenario FILE, RESULT.json or SWEEP.json
  std::string out_dir = ".";           // -o
  std::string name;                    // file name stem (default: the scenario's name, or "run")
  std::vector<std::string> overrides;  // --set, for a scenario FILE
  PlotStyle style;
  bool json = false;                   // print the written files as JSON
};

// How plot gets a result it does not have in a file: a job's result, and a
// scenario's run (on the server, or in-process with --local). Both return
// an exit code (exit_codes.hpp) and fill the Result, samples and scenario
// included.
using JobResultSource =
    std::function<int(const std::string& job_id, v1::Result& result, std::ostream& err)>;
using ScenarioResultSource =
    std::function<int(const v1::Scenario& scenario, v1::Result& result, std::ostream& err)>;

// Runs a scenario in-process and fills a Result as `simulate --json` would.
int local_run_result(const v1::Scenario& scenario, v1::Result& result, std::ostream& err);

int run_plot(const PlotOptions& options, const JobResultSource& job_source,
             const ScenarioResultSource& scenario_source, std::ostream& out, std::ostream& err);

// compare/sweep --plot DIR: the batch figures into DIR, named after `stem`.
int write_batch_plots(const std::string& dir, const std::string& stem, const PlotStyle& style,
                      const std::vector<std::string>& label_names,
                      const std::vector<BatchRow>& rows, std::ostream& err);

}  // namespace impactsim::client
