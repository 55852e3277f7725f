// The figures of a batch: against the first label, the impulse–peak-torque
// plane with its Pareto front, and the distributions of Monte Carlo trials.
#include <gtest/gtest.h>

#include <algorithm>
#include <sstream>

#include "plot.hpp"

namespace impactsim::client {
namespace {

BatchRow run(const std::string& label, double peak, double impulse, double floor = 0) {
  BatchRow r;
  r.labels = {label};
  r.valid = true;
  r.summary.set_end_reason(v1::END_REASON_IMPACT);
  r.summary.mutable_first_impact()->set_impulse(impulse);
  r.summary.add_peak_abs_tau(peak / 2);
  r.summary.add_peak_abs_tau(-peak);  // the largest |τ_i| counts, whatever its sign
  if (floor > 0) r.summary.mutable_impulse_floor()->set_impulse(floor);
  return r;
}

// A data block of a script: its lines.
std::vector<std::string> block(const std::string& script, const std::string& name) {
  const std::size_t begin = script.find("$" + name + " << EOD\n");
  EXPECT_NE(begin, std::string::npos) << name;
  std::vector<std::string> lines;
  if (begin == std::string::npos) return lines;
  std::istringstream in(script.substr(begin));
  std::string line;
  std::getline(in, line);
  while (std::getline(in, line) && line != "EOD") lines.push_back(line);
  return lines;
}

TEST(PlotBatch, TheParetoFrontIsWhatNothingBeatsInBoth) {
  //                  0          1          2          3          4          5
  const std::vector<std::pair<double, double>> p = {{5, 5}, {1, 9}, {3, 3}, {3, 3}, {9, 1}, {4, 6}};
  EXPECT_EQ(pareto_front(p), (std::vector<std::size_t>{1, 2, 4}));  // (3,3) once; (5,5), (4,6) beaten by (3,3)
  EXPECT_TRUE(pareto_front({}).empty());
  EXPECT_EQ(pareto_front({{2, 2}}), (std::vector<std::size_t>{0}));
  // Brute force on a grid of points: a front point is beaten by none, every other point by one.
  std::vector<std::pair<double, double>> q;
  for (int i = 0; i < 40; ++i) q.emplace_back((i * 37) % 17, (i * 11) % 13);
  const auto front = pareto_front(q);
  for (std::size_t i = 0; i < q.size(); ++i) {
    bool beaten = false;
    for (std::size_t j = 0; j < q.size(); ++j)
      beaten = beaten || (q[j].first <= q[i].first && q[j].second <= q[i].second && q[j] != q[i]);
    const bool on = std::find(front.begin(), front.end(), i) != front.end();
    if (on) {
      EXPECT_FALSE(beaten) << i;
    } else if (!beaten) {  // not on the front, beaten by none: an equal point is
      EXPECT_NE(std::find_if(front.begin(), front.end(), [&](std::size_t k) { return q[k] == q[i]; }), front.end())
          << i;
    }
  }
}

TEST(PlotBatch, ThePlaneMarksTheFrontAndTheSharedFloor) {
  std::vector<BatchRow> rows = {run("a", 200, 30, 13.6), run("b", 700, 14, 13.6), run("c", 800, 20, 13.6),
                                run("d", 150, 35, 13.6)};
  BatchRow failed = run("e", 10, 1, 13.6);
  failed.summary.set_end_reason(v1::END_REASON_FAILED);
  rows.push_back(failed);
  std::vector<Figure> figures;
  const std::string script = batch_plot_script({"variant"}, rows, "/tmp/x/p", {}, figures);
  ASSERT_EQ(figures.size(), 3u);
  EXPECT_EQ(figures[2].path, "/tmp/x/p-plane.svg");
  EXPECT_EQ(block(script, "PLANE0").size(), 4u);  // not the failed run
  EXPECT_EQ(block(script, "FRONT0"), (std::vector<std::string>{"150 35 \"d\"", "200 30 \"a\"", "700 14 \"b\""}));
  EXPECT_NE(script.find("impulse floor 13.6 N·s"), std::string::npos);
  EXPECT_NE(script.find("4 runs, 3 on the Pareto front"), std::string::npos);
  rows[1].summary.mutable_impulse_floor()->set_impulse(12.0);  // floors differ: none drawn
  EXPECT_EQ(batch_plot_script({"variant"}, rows, "/tmp/x/p", {}, figures).find("impulse floor"), std::string::npos);
}

TEST(PlotBatch, OneFrontPerPresetWhenThePresetIsAnAxis) {
  std::vector<BatchRow> rows = {run("1", 200, 30), run("2", 100, 40), run("3", 700, 14), run("4", 800, 20)};
  rows[0].labels.push_back("proposed");
  rows[1].labels.push_back("proposed");
  rows[2].labels.push_back("robust");
  rows[3].labels.push_back("robust");
  std::vector<Figure> figures;
  const std::string script = batch_plot_script({"controller.kappa", "controller.preset"}, rows, "/tmp/x/q", {}, figures);
  EXPECT_EQ(block(script, "FRONT0").size(), 2u);  // proposed: both
  EXPECT_EQ(block(script, "FRONT1").size(), 1u);  // robust: (700, 14) beats (800, 20)
  EXPECT_NE(script.find("Pareto front (robust)"), std::string::npos);
  EXPECT_NE(script.find("on the Pareto fronts (one per preset)"), std::string::npos);
  EXPECT_EQ(script.find("set logscale x"), std::string::npos);  // 100 to 800 N·m: linear
  rows[3] = run("4", 80000, 20);
  rows[3].labels.push_back("robust");
  EXPECT_NE(batch_plot_script({"controller.kappa", "controller.preset"}, rows, "/tmp/x/q", {}, figures)
                .find("set logscale x"),
            std::string::npos);  // 100 to 80000 N·m: over decades
}

TEST(PlotBatch, TrialsGetTheirDistributions) {
  std::vector<BatchRow> rows;
  for (int i = 0; i < 100; ++i) rows.push_back(run(std::to_string(i), 200 + i % 7, 30 + (i % 10) * 0.1));
  rows[5].summary.clear_first_impact();  // no impact: not in the distributions
  std::vector<Figure> figures;
  const std::string script = batch_plot_script({"trial", "walls[0].restitution"}, rows, "/tmp/x/t", {}, figures);
  ASSERT_EQ(figures.size(), 3u);
  EXPECT_EQ(figures[0].path, "/tmp/x/t-impulse-histogram.svg");
  EXPECT_EQ(figures[1].path, "/tmp/x/t-peak-torque-histogram.svg");
  EXPECT_EQ(figures[2].path, "/tmp/x/t-plane.svg");
  for (const char* name : {"HI", "HT"}) {
    const auto lines = block(script, name);
    EXPECT_EQ(lines.size(), 10u) << name;  // √99 ≈ 10 bins
    int total = 0;
    for (const std::string& l : lines) total += std::stoi(l.substr(l.find(' ') + 1));
    EXPECT_EQ(total, 99) << name;
  }
  EXPECT_NE(script.find("99 of 100 trials with an impact"), std::string::npos);
}

TEST(PlotBatch, LogXOnASweptAxisOfPositiveValues) {
  std::vector<BatchRow> rows(3);
  const char* dts[] = {"0.0005", "0.001", "0.002"};
  for (int i = 0; i < 3; ++i) {
    rows[i].labels = {dts[i]};
    rows[i].valid = true;
    rows[i].summary.mutable_first_impact()->set_impulse(100 + i);
    rows[i].summary.add_peak_abs_tau(1);
  }
  PlotStyle style;
  style.log_x = true;
  std::vector<Figure> figures;
  EXPECT_NE(batch_plot_script({"simulation.dt"}, rows, "/tmp/x/l", style, figures).find("set logscale x"),
            std::string::npos);
  EXPECT_EQ(batch_plot_script({"simulation.dt"}, rows, "/tmp/x/l", {}, figures).find("set logscale x"),
            std::string::npos);
  rows[0].labels = {"0"};
  const std::string zero = batch_plot_script({"controller.kappa"}, rows, "/tmp/x/z", style, figures);
  EXPECT_EQ(zero.find("set logscale x"), std::string::npos);
  EXPECT_NE(zero.find("--log-x ignored"), std::string::npos);
}

TEST(PlotBatch, CategoricalLabelsGetOneTickEach) {
  std::vector<BatchRow> rows(2);
  rows[0].labels = {"baseline"};
  rows[1].labels = {"proposed"};
  for (auto& r : rows) {
    r.valid = true;
    r.summary.mutable_first_impact()->set_impulse(100);
    r.summary.add_peak_abs_tau(1);
  }
  std::vector<Figure> figures;
  const std::string script = batch_plot_script({"variant"}, rows, "/tmp/x/c", {}, figures);
  EXPECT_NE(script.find("set xtics (\"baseline\" 0, \"proposed\" 1)"), std::string::npos) << script;
  ASSERT_EQ(figures.size(), 3u);  // impulse, peak torque, the plane
}

}  // namespace
}  // namespace impactsim::client
