// impactctl plot: the gnuplot scripts, the figures gnuplot draws from them
// (SVG parsed as XML, PNG by its signature), the sources a plot is drawn
// from and the errors of each.
#include "plot.hpp"

#include <expat.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include "exit_codes.hpp"
#include "local_commands.hpp"
#include "impactsim/schema/convert.hpp"
#include "impactsim/schema/document.hpp"
#include "support/temp_dir.hpp"
#include "support/comma_locale.hpp"

namespace impactsim::client {
namespace {

namespace fs = std::filesystem;
const std::string kExamples = IMPACTSIM_EXAMPLES_DIR;

std::string read(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

// What an SVG file holds, as an XML parser sees it.
struct Svg {
  bool well_formed = false;
  std::string error;
  std::string root;
  int paths = 0;
  std::string text;  // every <text>'s characters, one per line
};

Svg parse_svg(const std::string& path) {
  struct State {
    Svg svg;
    int depth = 0;
    int in_text = 0;
  } st;
  XML_Parser p = XML_ParserCreate("UTF-8");
  XML_SetUserData(p, &st);
  XML_SetElementHandler(
      p,
      [](void* u, const XML_Char* name, const XML_Char**) {
        auto* s = static_cast<State*>(u);
        const std::string n = name;
        if (s->depth++ == 0) s->svg.root = n;
        if (n == "path") ++s->svg.paths;
        if (n == "text") ++s->in_text;
      },
      [](void* u, const XML_Char* name) {
        auto* s = static_cast<State*>(u);
        --s->depth;
        if (std::string(name) == "text") {
          --s->in_text;
          s->svg.text += "\n";
        }
      });
  XML_SetCharacterDataHandler(p, [](void* u, const XML_Char* data, int len) {
    auto* s = static_cast<State*>(u);
    if (s->in_text > 0) s->svg.text.append(data, static_cast<std::size_t>(len));
  });
  const std::string body = read(path);
  st.svg.well_formed = XML_Parse(p, body.data(), static_cast<int>(body.size()), 1) == XML_STATUS_OK;
  if (!st.svg.well_formed)
    st.svg.error = std::string(XML_ErrorString(XML_GetErrorCode(p))) + " at line " +
                   std::to_string(XML_GetCurrentLineNumber(p));
  XML_ParserFree(p);
  return st.svg;
}

// A paper run, in-process, as `simulate --json` would carry it.
v1::Result paper_result(core::Preset preset) {
  v1::Result r;
  EXPECT_EQ(local_run_result(schema::to_proto(core::paper_scenario(preset)), r, std::cerr), kExitOk);
  return r;
}

class Plot : public ::testing::Test {
 protected:
  impactsim::testing::TempDir tmp_{"impactsim-plot-"};
  std::string dir_ = tmp_.path().string();
};

TEST_F(Plot, RunScriptCarriesEverySampleAndNamesItsFigures) {
  const v1::Result r = paper_result(core::Preset::baseline);
  core::Scenario s;
  ASSERT_TRUE(schema::to_core(r.scenario(), s).empty());
  std::vector<Figure> figures;
  PlotStyle style;
  style.formats = {"svg", "png"};
  const std::string script = run_plot_script(r, &s, dir_ + "/b", style, figures);
  ASSERT_EQ(figures.size(), 6u);
  EXPECT_EQ(figures[0].path, dir_ + "/b-arm.svg");
  EXPECT_EQ(figures[1].path, dir_ + "/b-torque.svg");
  EXPECT_EQ(figures[2].path, dir_ + "/b-h.svg");
  EXPECT_EQ(figures[5].path, dir_ + "/b-h.png");
  // One data line per sample (the paper run has fewer than the thinning limit).
  const std::size_t begin = script.find("$S << EOD\n"), end = script.find("EOD\n", begin + 10);
  ASSERT_NE(begin, std::string::npos);
  const std::string block = script.substr(begin, end - begin);
  EXPECT_EQ(std::count(block.begin(), block.end(), '\n') - 1, r.samples_size());
  EXPECT_NE(script.find("$WALLS"), std::string::npos);
  EXPECT_NE(script.find("±τL = 1000 N·m"), std::string::npos);
  // The floor pose: its joints by forward kinematics of the summary's pose.
  ASSERT_TRUE(r.summary().has_impulse_floor());
  const std::size_t fb = script.find("$FLOOR << EOD\n");
  ASSERT_NE(fb, std::string::npos);
  EXPECT_NE(script.find("floor pose (13.6 N·s)"), std::string::npos);
  const std::string floor_block = script.substr(fb + 14, script.find("EOD\n", fb + 14) - fb - 14);
  std::istringstream points(floor_block);
  std::vector<core::Vec2> joints;
  for (double x, y; points >> x >> y;) joints.emplace_back(x, y);
  ASSERT_EQ(joints.size(), 4u) << floor_block;
  const double tx = r.summary().impulse_floor().contact(0), ty = r.summary().impulse_floor().contact(1);
  EXPECT_NEAR(joints.back().x(), tx, 1e-6);
  EXPECT_NEAR(joints.back().y(), ty, 1e-6);
}

TEST_F(Plot, WithoutTheScenarioTheArmFigureIsLeftOut) {
  v1::Result r = paper_result(core::Preset::baseline);
  std::vector<Figure> figures;
  run_plot_script(r, nullptr, dir_ + "/b", {}, figures);
  ASSERT_EQ(figures.size(), 2u);
  EXPECT_EQ(figures[0].path, dir_ + "/b-torque.svg");
}

TEST_F(Plot, LongRunsAreThinnedButKeepTheirLastSample) {
  v1::Result r = paper_result(core::Preset::baseline);
  const v1::Sample last = r.samples(r.samples_size() - 1);
  while (r.samples_size() < 12000) *r.add_samples() = r.samples(r.samples_size() % 100);
  *r.add_samples() = last;
  std::vector<Figure> figures;
  const std::string script = run_plot_script(r, nullptr, dir_ + "/b", {}, figures);
  const std::size_t begin = script.find("$S << EOD\n"), end = script.find("EOD\n", begin + 10);
  const std::string block = script.substr(begin, end - begin);
  const auto lines = std::count(block.begin(), block.end(), '\n') - 1;
  EXPECT_LE(lines, 5001);
  EXPECT_GE(lines, 4000);
  char t[32];
  std::snprintf(t, sizeof t, "%.9g ", last.t());
  EXPECT_NE(block.rfind(std::string("\n") + t), std::string::npos) << "the last sample is kept";
}

TEST_F(Plot, ScenarioFileGivesThreeSvgFiguresThatParseAsXml) {
  PlotOptions o;
  o.source = kExamples + "/paper-proposed.yaml";
  o.out_dir = dir_ + "/figs";  // created
  std::ostringstream out, err;
  const int code = run_plot(o, nullptr, local_run_result, out, err);
  ASSERT_EQ(code, kExitOk) << err.str();
  struct Expect {
    std::string file;
    std::vector<std::string> texts;
  };
  const std::vector<Expect> expected = {
      {"paper-proposed-arm.svg", {"x [m]", "y [m]", "wall", "tip path", "pose at impact"}},
      {"paper-proposed-torque.svg", {"t [s]", "τ [N·m]", "τ1", "τ3", "±τL = 1000 N·m", "impact"}},
      {"paper-proposed-h.svg", {"H [1/kg]", "t [s]", "θ̈h1 torque term added", "θ̈h2 impact term added"}},
  };
  for (const Expect& e : expected) {
    const Svg svg = parse_svg(dir_ + "/figs/" + e.file);
    ASSERT_TRUE(svg.well_formed) << e.file << ": " << svg.error;
    EXPECT_EQ(svg.root, "svg") << e.file;
    EXPECT_GT(svg.paths, 3) << e.file;
    for (const std::string& t : e.texts) EXPECT_NE(svg.text.find(t), std::string::npos) << e.file << " lacks '" << t << "'";
    EXPECT_NE(out.str().find(dir_ + "/figs/" + e.file), std::string::npos) << out.str();
  }
  EXPECT_TRUE(fs::exists(dir_ + "/figs/paper-proposed.gp")) << "the script is kept beside the figures";
}

TEST_F(Plot, PngBesideSvgAndJsonListing) {
  PlotOptions o;
  o.source = kExamples + "/paper-baseline.yaml";
  o.out_dir = dir_;
  o.name = "base line";  // sanitized
  o.json = true;
  o.style.formats = {"svg", "png"};
  std::ostringstream out, err;
  ASSERT_EQ(run_plot(o, nullptr, local_run_result, out, err), kExitOk) << err.str();
  for (const char* f : {"base-line-arm.png", "base-line-torque.png", "base-line-h.png"}) {
    const std::string png = read(dir_ + "/" + f);
    ASSERT_GT(png.size(), 8u) << f;
    EXPECT_EQ(png.substr(0, 8), std::string("\x89PNG\r\n\x1a\n", 8)) << f;
  }
  // The listing is JSON (YAML parses it) with six figures.
  EXPECT_EQ(out.str().rfind("{\"script\": ", 0), 0u) << out.str();
  EXPECT_NE(out.str().find("base-line-h.png"), std::string::npos);
}

TEST_F(Plot, SavedResultJsonIsPlottedOnItsOwn) {
  const v1::Result r = paper_result(core::Preset::baseline);
  {
    std::ofstream f(dir_ + "/result.json");
    f << schema::to_json(r);
  }
  PlotOptions o;
  o.source = dir_ + "/result.json";
  o.out_dir = dir_;
  std::ostringstream out, err;
  ASSERT_EQ(run_plot(o, nullptr, nullptr, out, err), kExitOk) << err.str();
  EXPECT_TRUE(parse_svg(dir_ + "/result-arm.svg").well_formed);
  EXPECT_TRUE(err.str().empty()) << err.str();

  // Without its scenario: a warning, and the two figures that need none.
  v1::Result bare = r;
  bare.clear_scenario();
  {
    std::ofstream f(dir_ + "/bare.json");
    f << schema::to_json(bare);
  }
  o.source = dir_ + "/bare.json";
  std::ostringstream out2, err2;
  ASSERT_EQ(run_plot(o, nullptr, nullptr, out2, err2), kExitOk) << err2.str();
  EXPECT_NE(err2.str().find("carries no scenario"), std::string::npos);
  EXPECT_FALSE(fs::exists(dir_ + "/bare-arm.svg"));
  EXPECT_TRUE(parse_svg(dir_ + "/bare-torque.svg").well_formed);
}

TEST_F(Plot, JobIdsGoToTheJobSource) {
  const v1::Result r = paper_result(core::Preset::baseline);
  std::string asked;
  PlotOptions o;
  o.source = "j-000042-abc";
  o.out_dir = dir_;
  std::ostringstream out, err;
  const int code = run_plot(
      o,
      [&](const std::string& id, v1::Result& result, std::ostream&) {
        asked = id;
        result = r;
        return kExitOk;
      },
      nullptr, out, err);
  ASSERT_EQ(code, kExitOk) << err.str();
  EXPECT_EQ(asked, "j-000042-abc");
  EXPECT_TRUE(fs::exists(dir_ + "/j-000042-abc-torque.svg"));
  // A source that fails passes its exit code through.
  const int unreachable = run_plot(
      o, [](const std::string&, v1::Result&, std::ostream&) { return kExitUnreachable; }, nullptr, out, err);
  EXPECT_EQ(unreachable, kExitUnreachable);
}

TEST_F(Plot, SweepJsonRoundTripsAndPlotsAgainstTheSweptValue) {
  BatchOptions b;
  b.file = kExamples + "/paper-proposed.yaml";
  b.axes = {"controller.kappa=0:10000:3", "controller.preset=proposed,robust"};
  b.json = true;
  b.plot_dir = dir_ + "/sweep";
  std::ostringstream json, err;
  ASSERT_EQ(run_sweep(b, json, err), kExitOk) << err.str();
  // No dot debris in the file names (issue 15): controller.kappa → controller-kappa.
  EXPECT_TRUE(parse_svg(dir_ + "/sweep/paper-proposed-sweep-controller-kappa-impulse.svg").well_formed);

  std::vector<std::string> names;
  std::vector<BatchRow> rows;
  std::string error;
  ASSERT_TRUE(parse_batch_json(json.str(), names, rows, error)) << error;
  EXPECT_EQ(names, (std::vector<std::string>{"controller.kappa", "controller.preset"}));
  ASSERT_EQ(rows.size(), 6u);
  EXPECT_TRUE(rows[0].valid);
  EXPECT_GT(rows[0].summary.first_impact().impulse(), 0);

  {
    std::ofstream f(dir_ + "/sweep.json");
    f << json.str();
  }
  PlotOptions o;
  o.source = dir_ + "/sweep.json";
  o.out_dir = dir_;
  std::ostringstream out;
  ASSERT_EQ(run_plot(o, nullptr, nullptr, out, err), kExitOk) << err.str();
  const Svg impulse = parse_svg(dir_ + "/sweep-impulse.svg");
  ASSERT_TRUE(impulse.well_formed) << impulse.error;
  EXPECT_NE(impulse.text.find("controller.kappa"), std::string::npos);
  EXPECT_NE(impulse.text.find("impulse [N·s]"), std::string::npos);
  EXPECT_NE(impulse.text.find("preset=robust"), std::string::npos) << "one series per other label";
  const Svg peak = parse_svg(dir_ + "/sweep-peak-torque.svg");
  ASSERT_TRUE(peak.well_formed) << peak.error;
  EXPECT_NE(peak.text.find("peak torque [N·m]"), std::string::npos);
}

// compare --plot DIR and plot of what compare --json printed draw the same
// figures: share_of_reduction, which compare --json writes beside the
// labels of the rows that have one, is a result, not a label.
TEST_F(Plot, ACompareJsonPlotsAsCompareDoes) {
  BatchOptions b;
  b.file = kExamples + "/paper-proposed.yaml";
  b.variants = {"min_norm", "baseline", "proposed"};
  b.json = true;
  b.plot_dir = dir_ + "/compare";
  std::ostringstream json, err;
  ASSERT_EQ(run_compare(b, json, err), kExitOk) << err.str();
  ASSERT_NE(json.str().find("\"share_of_reduction\""), std::string::npos) << json.str();
  std::vector<std::string> names;
  std::vector<BatchRow> rows;
  std::string error;
  ASSERT_TRUE(parse_batch_json(json.str(), names, rows, error)) << error;
  EXPECT_EQ(names, (std::vector<std::string>{"variant"}));
  ASSERT_EQ(rows.size(), 3u);
  EXPECT_EQ(rows[2].labels, (std::vector<std::string>{"proposed"}));
  {
    std::ofstream f(dir_ + "/compare.json");
    f << json.str();
  }
  PlotOptions o;
  o.source = dir_ + "/compare.json";
  o.out_dir = dir_ + "/plot";
  o.name = "paper-proposed-compare";
  std::ostringstream out;
  ASSERT_EQ(run_plot(o, nullptr, nullptr, out, err), kExitOk) << err.str();
  std::string from_compare = read(dir_ + "/compare/paper-proposed-compare.gp");
  std::string from_json = read(dir_ + "/plot/paper-proposed-compare.gp");
  ASSERT_FALSE(from_compare.empty());
  for (std::size_t at; (at = from_compare.find(dir_ + "/compare/")) != std::string::npos;)
    from_compare.replace(at, dir_.size() + 9, "DIR/");
  for (std::size_t at; (at = from_json.find(dir_ + "/plot/")) != std::string::npos;)
    from_json.replace(at, dir_.size() + 6, "DIR/");
  EXPECT_EQ(from_json, from_compare);
  // A row with no share (no impact, or none to reduce) has the labels of one with a share.
  ASSERT_TRUE(parse_batch_json(R"([{"variant": "baseline", "share_of_reduction": 0, "summary": {}},
                                  {"variant": "proposed", "summary": {}}])",
                               names, rows, error))
      << error;
  EXPECT_EQ(names, (std::vector<std::string>{"variant"}));
}

TEST_F(Plot, FileNamesHaveNoBracketOrDotDebris) {
  EXPECT_EQ(sanitize_stem("paper-proposed-sweep-walls[0].restitution"), "paper-proposed-sweep-walls-0-restitution");
  EXPECT_EQ(sanitize_stem("base line"), "base-line");
  EXPECT_EQ(sanitize_stem("[]"), "run");
  BatchOptions b;
  b.file = kExamples + "/paper-proposed.yaml";
  b.axes = {"walls[0].restitution=0,0.5"};
  b.plot_dir = dir_;
  std::ostringstream out, err;
  ASSERT_EQ(run_sweep(b, out, err), kExitOk) << err.str();
  EXPECT_TRUE(fs::exists(dir_ + "/paper-proposed-sweep-walls-0-restitution-impulse.svg")) << err.str();
}

// Issue 15: before, a robust run of paper-proposed.yaml was titled "paper-proposed".
TEST_F(Plot, TitlesNameTheVariantDrawn) {
  PlotOptions o;
  o.source = kExamples + "/paper-proposed.yaml";
  o.overrides = {"controller.preset=robust"};
  o.out_dir = dir_;
  std::ostringstream out, err;
  ASSERT_EQ(run_plot(o, nullptr, local_run_result, out, err), kExitOk) << err.str();
  for (const char* f : {"-arm.svg", "-torque.svg", "-h.svg"}) {
    const Svg svg = parse_svg(dir_ + "/paper-proposed" + f);
    ASSERT_TRUE(svg.well_formed) << f << svg.error;
    EXPECT_NE(svg.text.find("paper-proposed (robust): "), std::string::npos) << f << ":\n" << svg.text;
  }
  // The preset the name already says is not repeated; --name is the title as given.
  EXPECT_EQ(variant_name(paper_result(core::Preset::baseline)), "paper-baseline");
  o.overrides.clear();
  o.name = "my run";
  std::ostringstream out2;
  ASSERT_EQ(run_plot(o, nullptr, local_run_result, out2, err), kExitOk) << err.str();
  EXPECT_NE(parse_svg(dir_ + "/my-run-torque.svg").text.find("my run: joint torques"), std::string::npos);
}

// A local plot's title names the preset the file named, as a server's
// does, though another preset decides more of the controller.
TEST_F(Plot, ALocalPlotIsTitledWithThePresetTheFileNamed) {
  std::string text = read(kExamples + "/paper-baseline.yaml");
  text.replace(text.find("name: paper-baseline"), 20, "name: named-preset");
  {
    std::ofstream f(dir_ + "/named.yaml");
    f << text;
  }
  PlotOptions o;
  o.source = dir_ + "/named.yaml";
  o.overrides = {"controller.impact_term=switched"};
  o.out_dir = dir_;
  std::ostringstream out, err;
  ASSERT_EQ(run_plot(o, nullptr, local_run_result, out, err), kExitOk) << err.str();
  const Svg torque = parse_svg(dir_ + "/named-preset-torque.svg");
  ASSERT_TRUE(torque.well_formed) << torque.error;
  EXPECT_NE(torque.text.find("named-preset (baseline): "), std::string::npos) << torque.text;
}

// Issue 15: before, peaks 1000× τL squashed ±τL onto the time axis.
TEST_F(Plot, TorqueLimitsStayVisibleWhenThePeaksAreFarAboveThem) {
  v1::Result r = paper_result(core::Preset::baseline);
  core::Scenario s;
  ASSERT_TRUE(schema::to_core(r.scenario(), s).empty());
  r.mutable_samples(10)->set_tau(1, 1.0e6);  // 1000 × τL = 1000 N·m
  std::vector<Figure> figures;
  const std::string script = run_plot_script(r, &s, dir_ + "/big", {}, figures);
  EXPECT_NE(script.find("set yrange [-3000:3000]"), std::string::npos) << script.substr(0, 2000);
  std::string error;
  ASSERT_TRUE(render(script, dir_ + "/big.gp", {}, error)) << error;
  const Svg svg = parse_svg(dir_ + "/big-torque.svg");
  ASSERT_TRUE(svg.well_formed) << svg.error;
  EXPECT_NE(svg.text.find("±τL = 1000 N·m"), std::string::npos) << svg.text;
  EXPECT_NE(svg.text.find("off scale: peak |τ2| = 1e+06 N·m"), std::string::npos) << svg.text;
  // Peaks within a few times τL are drawn as they are.
  std::vector<Figure> f2;
  EXPECT_EQ(run_plot_script(paper_result(core::Preset::baseline), &s, dir_ + "/b", {}, f2).find("off scale"),
            std::string::npos);
}

TEST_F(Plot, ErrorsNameTheProblem) {
  std::ostringstream out;
  auto fails = [&](PlotOptions o, const std::string& message, int code = kExitInvalidInput) {
    std::ostringstream err;
    if (o.out_dir == ".") o.out_dir = dir_;
    EXPECT_EQ(run_plot(o, nullptr, local_run_result, out, err), code) << message;
    EXPECT_NE(err.str().find(message), std::string::npos) << err.str();
  };
  PlotOptions o;
  o.source = kExamples + "/paper-baseline.yaml";
  o.style.gnuplot = "/nonexistent/gnuplot";
  fails(o, "install gnuplot-nox");
  o = {};
  o.source = kExamples + "/paper-baseline.yaml";
  o.style.formats = {"pdf"};
  fails(o, "--format: 'pdf' is not one of svg, png");
  o = {};
  o.source = dir_ + "/missing.yaml";
  fails(o, "no such file");
  o = {};
  o.source = kExamples + "/paper-baseline.yaml";
  o.overrides = {"simulation.dt=-1"};
  fails(o, "simulation.dt");
  o = {};
  o.source = "j-1";
  o.overrides = {"simulation.dt=0.001"};
  fails(o, "--set changes a scenario FILE");
  // A result saved without samples has nothing to draw.
  v1::Result r = paper_result(core::Preset::baseline);
  r.clear_samples();
  {
    std::ofstream f(dir_ + "/nosamples.json");
    f << schema::to_json(r);
  }
  o = {};
  o.source = dir_ + "/nosamples.json";
  fails(o, "has no samples to plot");
  // An output directory that cannot be made.
  {
    std::ofstream f(dir_ + "/file");
    f << "x";
  }
  o = {};
  o.source = kExamples + "/paper-baseline.yaml";
  o.out_dir = dir_ + "/file/sub";
  fails(o, "-o " + dir_ + "/file/sub");
  // A batch that is not one.
  {
    std::ofstream f(dir_ + "/bad.json");
    f << "[{\"x\": \"1\", \"summary\": {\"bogus\": 1}}]";
  }
  o = {};
  o.source = dir_ + "/bad.json";
  fails(o, "[0].summary");
}

// gnuplot reads the scripts' numbers with a '.': the same script under a
// comma locale, for a run and for a sweep of more than 1000 points (whose
// indices a grouping locale would write as 1.000).
TEST_F(Plot, ScriptsAreTheSameUnderACommaLocale) {
  const core::Scenario s = core::paper_scenario(core::Preset::baseline);
  v1::Result r;
  schema::to_proto(core::simulate(s), s.name, r);
  std::vector<BatchRow> rows(1001);
  for (std::size_t i = 0; i < rows.size(); ++i) {
    rows[i].labels = {"v" + std::to_string(i)};
    rows[i].valid = true;
    rows[i].summary.mutable_first_impact()->set_impulse(100.5 + static_cast<double>(i));
    rows[i].summary.add_peak_abs_tau(1.25);
  }
  std::vector<Figure> figures;
  const std::string run = run_plot_script(r, &s, dir_ + "/b", {}, figures);
  const std::string batch = batch_plot_script({"variant"}, rows, dir_ + "/c", {}, figures);
  testing::CommaLocale comma;
  SCOPED_TRACE(comma.describe());
  EXPECT_EQ(run_plot_script(r, &s, dir_ + "/b", {}, figures), run);
  EXPECT_EQ(batch_plot_script({"variant"}, rows, dir_ + "/c", {}, figures), batch);
  EXPECT_NE(batch.find("\"v1000\" 1000"), std::string::npos);
}

}  // namespace
}  // namespace impactsim::client
