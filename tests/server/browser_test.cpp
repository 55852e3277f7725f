// The live view in a real browser: an impactsim-server with --http and a
// token, headless Chromium on its page, a paced job submitted with impactctl.
// What is checked is read from the page's own state (window.impactsim) and
// its DOM, never from the clock.
#include <google/protobuf/util/json_util.h>
#include <google/protobuf/util/message_differencer.h>
#include <gtest/gtest.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <thread>

#include "support/browser.hpp"
#include "support/server_fixture.hpp"
#include "support/temp_dir.hpp"

namespace impactsim::testing {
namespace {

using namespace process_tests;
using google::protobuf::Struct;

constexpr const char* kToken = "browser-test-token";

Struct parse(const std::string& json) {
  Struct s;
  EXPECT_TRUE(google::protobuf::util::JsonStringToMessage(json, &s).ok()) << json.substr(0, 500);
  return s;
}

const google::protobuf::Value& at(const Struct& s, const std::string& name) {
  static const google::protobuf::Value none;
  auto it = s.fields().find(name);
  return it == s.fields().end() ? none : it->second;
}

// The page's state, polled until `done` holds (up to 90 s: a loaded CI machine).
Struct wait_for_page(Browser& browser, const std::function<bool(const Struct&)>& done, const std::string& what) {
  Struct state;
  std::string error;
  for (int i = 0; i < 900; ++i) {
    const std::string json = browser.evaluate("JSON.stringify(window.impactsim.testState())", error);
    EXPECT_TRUE(error.empty()) << error;
    if (!error.empty()) return state;
    state = parse(json);
    if (done(state)) return state;
    browser.pump(std::chrono::milliseconds(100));
  }
  std::string json;
  google::protobuf::util::MessageToJsonString(state, &json);
  ADD_FAILURE() << "the page never showed " << what << "; its state: " << json.substr(0, 3000);
  return state;
}

bool lists_job(const Struct& state, const std::string& id, const std::string& job_state = "") {
  for (const auto& j : at(state, "jobs").list_value().values()) {
    const Struct& job = j.struct_value();
    if (at(job, "job_id").string_value() == id && (job_state.empty() || at(job, "state").string_value() == job_state))
      return true;
  }
  return false;
}

TEST(BrowserTest, LiveViewFollowsAPacedJobAndShowsItsSummary) {
  ASSERT_TRUE(std::filesystem::exists(kChromium)) << "scripts/install-deps.sh installs Debian's chromium";
  TempDir dir;
  ServerProcess server(kServer, dir.path().string(),
                       {"--http", "127.0.0.1:0", "--http-port-file", dir.file("http-port"), "--token", kToken,
                        "--dds-domain", "41"});
  ASSERT_TRUE(server.started()) << server.log();
  int http_port = 0;
  std::ifstream(dir.file("http-port")) >> http_port;
  ASSERT_GT(http_port, 0) << server.log();
  const std::string base = "http://127.0.0.1:" + std::to_string(http_port);
  const std::string ctl = kCtl + " --server " + server.address() + " --token " + kToken + " ";

  Browser browser;
  ASSERT_TRUE(browser.started());
  std::string error;
  ASSERT_TRUE(browser.open_page(error)) << error << browser.log();
  // The token once in the address; the server moves it into a cookie.
  ASSERT_TRUE(browser.navigate(base + "/?token=" + kToken, error)) << error;
  wait_for_page(browser, [](const Struct& s) { return at(s, "connected").bool_value(); }, "its event stream open");

  // A paced job (half real time: about 2.4 s of wall time for 1.18 s simulated).
  const ProcessResult submitted =
      run_command(ctl + "submit " + kExamples + "/paper-proposed.yaml --set stream.realtime_factor=0.5");
  ASSERT_EQ(submitted.exit_code, 0) << submitted.err;
  std::string id = submitted.out;
  while (!id.empty() && (id.back() == '\n' || id.back() == ' ')) id.pop_back();
  id = id.substr(id.rfind('\n') + 1);

  // The page lists the job and, following it, draws its states as they come.
  Struct state = wait_for_page(
      browser,
      [&](const Struct& s) {
        return lists_job(s, id) && at(s, "selected").string_value() == id &&
               at(at(s, "states").struct_value(), "whileRunning").number_value() >= 20;
      },
      "the running job's states");
  const std::filesystem::path artifacts = IMPACTSIM_ARTIFACTS_DIR;
  std::filesystem::create_directories(artifacts);
  const std::string shot = (artifacts / "live-view.png").string();
  ASSERT_TRUE(browser.screenshot(shot, error)) << error;
  std::ifstream png(shot, std::ios::binary);
  std::string magic(8, '\0');
  png.read(magic.data(), 8);
  EXPECT_EQ(magic, "\x89PNG\r\n\x1a\n");

  state = wait_for_page(
      browser,
      [&](const Struct& s) { return lists_job(s, id, "succeeded") && at(s, "summary").has_struct_value(); },
      "the finished job's summary");

  // One update per publish period: the states it received are consecutive
  // (every publish_every-th sample, none missing) up to the last one the
  // server published.
  const Struct& states = at(state, "states").struct_value();
  const auto& indices = at(states, "indices").list_value().values();
  ASSERT_GE(indices.size(), 20);
  for (int i = 1; i < indices.size(); ++i)
    ASSERT_EQ(indices[i].number_value() - indices[i - 1].number_value(), 10) << "a gap after state " << i - 1;
  const double published = at(states, "published").number_value();
  EXPECT_GT(published, 100);
  EXPECT_EQ(indices[indices.size() - 1].number_value(), 10 * (published - 1))
      << "the page missed the last states";
  EXPECT_GT(at(states, "whileRunning").number_value(), 0);

  // The summary it shows is impactctl result's, field for field.
  const ProcessResult result = run_command(ctl + "result " + id + " --json --no-samples");
  ASSERT_EQ(result.exit_code, 0) << result.err;
  const Struct expected = at(parse(result.out), "summary").struct_value();
  const Struct& shown = at(state, "summary").struct_value();
  std::string diff;
  google::protobuf::util::MessageDifferencer differ;
  differ.ReportDifferencesToString(&diff);
  EXPECT_TRUE(differ.Compare(expected, shown)) << diff;
  // And the table on the page says the same impulse.
  bool impulse_shown = false;
  for (const auto& row : at(state, "summaryText").list_value().values()) {
    const auto& cells = row.list_value().values();
    if (cells.size() == 2 && cells[0].string_value() == "first_impact.impulse") {
      impulse_shown = true;
      EXPECT_EQ(std::stod(cells[1].string_value()),
                at(at(expected, "first_impact").struct_value(), "impulse").number_value());
    }
  }
  EXPECT_TRUE(impulse_shown);

  // The compare view: a second job, both checked, compared; the table and
  // the page's state say what impactctl result says.
  const ProcessResult second = run_command(ctl + "submit " + kExamples + "/paper-baseline.yaml");
  ASSERT_EQ(second.exit_code, 0) << second.err;
  std::string second_id = second.out;
  while (!second_id.empty() && (second_id.back() == '\n' || second_id.back() == ' ')) second_id.pop_back();
  second_id = second_id.substr(second_id.rfind('\n') + 1);
  wait_for_page(browser, [&](const Struct& s) { return lists_job(s, second_id, "succeeded"); },
                "the second job finished");
  for (const std::string& job : {id, second_id}) {
    const std::string clicked = browser.evaluate(
        "(() => { const b = document.querySelector('#jobs input[value=\"" + job +
            "\"]'); if (!b || b.disabled) return 'no box'; if (!b.checked) b.click(); return 'ok'; })()",
        error);
    ASSERT_EQ(clicked, "ok") << job << " " << error;
  }
  ASSERT_EQ(browser.evaluate("(() => { document.getElementById('compare-button').click(); return 'ok'; })()", error),
            "ok")
      << error;
  state = wait_for_page(
      browser, [](const Struct& s) { return at(s, "compare").list_value().values_size() == 2; }, "the comparison");
  std::map<std::string, double> impulses;
  for (const auto& c : at(state, "compare").list_value().values()) {
    const Struct& entry = c.struct_value();
    const std::string job = at(entry, "job").string_value();
    const ProcessResult r = run_command(ctl + "result " + job + " --json --no-samples");
    ASSERT_EQ(r.exit_code, 0) << r.err;
    const Struct want = at(parse(r.out), "summary").struct_value();
    EXPECT_TRUE(google::protobuf::util::MessageDifferencer::Equals(want, at(entry, "summary").struct_value())) << job;
    impulses[job] = at(at(want, "first_impact").struct_value(), "impulse").number_value();
    EXPECT_GT(at(entry, "points").number_value(), 100) << "H(t) drawn from its samples";
  }
  EXPECT_EQ(impulses.size(), 2u);
  const auto& rows = at(state, "compareText").list_value().values();
  ASSERT_EQ(rows.size(), 2);
  for (const auto& row : rows) {
    const auto& cells = row.list_value().values();
    ASSERT_GE(cells.size(), 3);
    const std::string job = cells[0].string_value();
    ASSERT_EQ(impulses.count(job), 1u) << job;
    EXPECT_NEAR(std::stod(cells[2].string_value()), impulses[job], 1e-5 * impulses[job]) << job;
  }

  // No console error, no exception, no failed load.
  EXPECT_TRUE(browser.console_errors().empty()) << browser.console_errors().front();
  EXPECT_EQ(at(state, "errors").list_value().values_size(), 0);

  // Without the token (a fresh browser context: no cookie) the page refuses.
  ASSERT_TRUE(browser.open_page(error, /*isolated=*/true)) << error;
  ASSERT_TRUE(browser.navigate(base + "/", error)) << error;
  const std::string body = browser.evaluate("document.body.innerText", error);
  EXPECT_NE(body.find("needs a token"), std::string::npos) << body;
  EXPECT_EQ(browser.evaluate("fetch('/api/jobs').then(r => String(r.status))", error), "401") << error;
  EXPECT_EQ(browser.evaluate("fetch('/api/jobs?token=wrong').then(r => String(r.status))", error), "401") << error;
}

}  // namespace
}  // namespace impactsim::testing
