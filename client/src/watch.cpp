#include "watch.hpp"

#include <cctype>
#include <limits>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <system_error>
#include <iostream>
#include <map>
#include <ostream>

#include "exit_codes.hpp"
#include "impactsim/schema/numbers.hpp"
#include "text_out.hpp"
#include "impactsim/dds/live_state.hpp"

namespace impactsim::client {

using schema::format_fixed;
using schema::format_general;
using schema::parse_number;
using schema::parse_number_prefix;

namespace {

std::atomic<int> g_interrupted{0};  // the signal that interrupted the watch
extern "C" void on_interrupt(int sig) { g_interrupted = sig; }

struct JobView {
  std::int64_t states = 0;  // received
  double progress = 0, sim_time = 0, h = 0, kappa = 0, peak_tau = 0;
  // The first impact's time, once a status told it: the peak covers the
  // summary's window (before the first impact).
  double first_impact = std::numeric_limits<double>::infinity();
  core::TermSet terms = 0;
  std::string state = "queued";
};

void write_csv_header(std::ostream& csv) {
  csv << "job_id,sample_index,t,wall_time_ns,theta,theta_dot,tau,x,y,xdot,ydot,h,kappa";
  for (const core::TermInfo& t : core::kTerms) csv << "," << t.name << "_added";
  csv << ",progress\n";
}

// The terms of a set as "<name>_added": true/false JSON members.
std::string json_terms(core::TermSet set) {
  std::string s;
  for (const core::TermInfo& t : core::kTerms)
    s += ", \"" + std::string(t.name) + "_added\": " + (core::contains(set, t.term) ? "true" : "false");
  return s;
}

// One letter per term, upper case while added: "TI-" for torque and impact.
std::string term_letters(core::TermSet set) {
  std::string s;
  for (const core::TermInfo& t : core::kTerms)
    s += core::contains(set, t.term) ? static_cast<char>(std::toupper(static_cast<unsigned char>(t.name[0]))) : '-';
  return s;
}

std::string joined(const std::vector<double>& v) {
  std::string s;
  for (std::size_t i = 0; i < v.size(); ++i) s += (i ? ";" : "") + format_general(v[i], 17);
  return s;
}

}  // namespace

int run_watch(const WatchOptions& o, std::ostream& out, std::ostream& err) {
  if (o.job_id.empty() && !o.all) {
    err << "error: give a JOB id, or --all to follow every job\n";
    return kExitInvalidInput;
  }
  dds::Options opts;
  opts.domain = o.domain;
  opts.best_effort_state = o.best_effort;
  std::string error;
  auto sub = dds::Subscriber::create(opts, error);
  if (!sub) {
    err << "error: DDS cannot start: " << error << " (" << dds::config_source() << ")\n";
    return kExitInvalidInput;
  }
  std::ofstream csv;
  if (!o.csv_path.empty()) {
    if (const auto parent = std::filesystem::path(o.csv_path).parent_path(); !parent.empty()) {
      std::error_code ec;
      std::filesystem::create_directories(parent, ec);
      if (ec) {
        err << "error: cannot create " << parent.string() << " for " << o.csv_path << ": " << ec.message() << "\n";
        return kExitInvalidInput;
      }
    }
    csv.open(o.csv_path);
    if (!csv) {
      err << "error: cannot write " << o.csv_path << ": " << std::strerror(errno) << "\n";
      return kExitInvalidInput;
    }
    write_csv_header(csv);
  }
  std::signal(SIGINT, on_interrupt);
  std::signal(SIGTERM, on_interrupt);
  const bool tty = !o.quiet && !o.raw && !o.json && isatty(STDERR_FILENO);
  const bool colour = !o.json && &out == &std::cout && colour_enabled(STDOUT_FILENO);
  const auto start = std::chrono::steady_clock::now();
  // DDS keeps each job's last status for late joiners (TRANSIENT_LOCAL): with
  // --all, a status that says "finished" and was published before this
  // watcher started is an old job's, not an event (unless --finished).
  const std::int64_t started_ns = dds::now_ns();
  // Say when a server's writers have been matched (tests and scripts wait for it).
  bool announced = false;
  std::map<std::string, JobView> views;
  int finished = 0, failed = 0;
  // Finished jobs whose last joint states may still be on their way.
  std::map<std::string, std::pair<dds::StatusRecord, std::chrono::steady_clock::time_point>> ending;
  auto report_end = [&](const dds::StatusRecord& st) {
    if (tty) err << "\n";
    ++finished;
    if (st.state_name != "succeeded") ++failed;
    const bool done = !o.job_id.empty() || (o.jobs > 0 && finished >= o.jobs);
    if (o.json) {
      out << "{\"type\": \"end\", \"job_id\": " << json_string(st.job_id) << ", \"state\": "
          << json_string(st.state_name) << ", \"end_reason\": " << json_string(st.end_reason)
          << ", \"states_received\": " << std::to_string(views[st.job_id].states)
          << ", \"states_published\": " << std::to_string(st.states_published);
      if (st.has_impact)
        out << ", \"impact_time\": " << json_number(st.impact_time) << ", \"impulse\": "
            << json_number(st.impulse) << ", \"h_at_impact\": " << json_number(st.h_at_impact);
      if (!st.peak_abs_tau.empty())
        out << ", \"peak_abs_tau\": " << json_numbers(st.peak_abs_tau);
      if (!st.error.empty()) out << ", \"error\": " << json_string(st.error);
      out << "}\n" << std::flush;
      return done;
    }
    out << st.job_id << " "
        << paint(st.state_name, st.state_name == "succeeded" ? Colour::green : Colour::red, colour);
    if (!st.end_reason.empty()) out << " (" << st.end_reason << ")";
    if (st.has_impact) {
      char buf[120];
      std::snprintf(buf, sizeof buf, ": impact at t = %.6f s, impulse %.3f N*s, H %.6f", st.impact_time,
                    st.impulse, st.h_at_impact);
      out << buf;
    }
    if (!st.peak_abs_tau.empty()) {
      double peak = 0;
      for (double t : st.peak_abs_tau) peak = std::max(peak, t);
      out << ", peak |tau| " << format_fixed(peak, 1) << " N*m (the summary's: before the first impact)";
    }
    if (!st.error.empty()) out << " — " << st.error;
    out << "\n" << std::flush;
    return done;
  };
  while (!g_interrupted) {
    if (o.timeout > 0 && std::chrono::steady_clock::now() - start > std::chrono::duration<double>(o.timeout)) {
      if (tty) err << "\n";
      err << "error: no end within " << o.timeout << " s (--timeout)\n";
      return kExitUnreachable;
    }
    sub->wait(std::chrono::milliseconds(100));
    if (!announced && sub->matched_publishers() > 0) {
      announced = true;
      if (!o.quiet)
        err << "impactctl watch: subscribed on DDS domain " << o.domain << ", "
            << sub->matched_publishers() << " publisher(s) matched\n";
    }
    for (const dds::StateRecord& s : sub->take_states()) {
      if (!o.job_id.empty() && s.job_id != o.job_id) continue;
      JobView& v = views[s.job_id];
      ++v.states;
      v.progress = s.progress;
      v.sim_time = s.sim_time;
      v.h = s.h;
      v.kappa = s.kappa;
      v.terms = s.terms;
      v.state = "running";
      if (s.sim_time <= v.first_impact)
        for (double t : s.tau) v.peak_tau = std::max(v.peak_tau, std::abs(t));
      if (o.json) {
        out << "{\"type\": \"state\", \"job_id\": " << json_string(s.job_id)
            << ", \"sample_index\": " << std::to_string(s.sample_index) << ", \"t\": " << json_number(s.sim_time)
            << ", \"wall_time_ns\": " << std::to_string(s.wall_time_ns) << ", \"theta\": " << json_numbers(s.theta)
            << ", \"theta_dot\": " << json_numbers(s.theta_dot) << ", \"tau\": " << json_numbers(s.tau)
            << ", \"x\": " << json_numbers({s.x[0], s.x[1]}) << ", \"xdot\": "
            << json_numbers({s.xdot[0], s.xdot[1]}) << ", \"h\": " << json_number(s.h)
            << ", \"kappa\": " << json_number(s.kappa) << json_terms(s.terms)
            << ", \"progress\": " << json_number(s.progress)
            << "}\n";
      } else if (o.raw) {
        out << s.job_id << " " << std::to_string(s.sample_index) << " t=" << format_general(s.sim_time, 6)
            << " theta=" << joined(s.theta) << " tau=" << joined(s.tau) << " H=" << format_general(s.h, 6)
            << " kappa=" << format_general(s.kappa, 6) << " terms=" << core::describe(s.terms) << "\n";
      }
      if (csv) {
        // Every number as to_chars writes it: the same bytes in any locale.
        csv << s.job_id << "," << std::to_string(s.sample_index) << "," << format_general(s.sim_time, 17) << ","
            << std::to_string(s.wall_time_ns) << "," << joined(s.theta) << "," << joined(s.theta_dot) << ","
            << joined(s.tau);
        for (double x : {s.x[0], s.x[1], s.xdot[0], s.xdot[1], s.h, s.kappa}) csv << "," << format_general(x, 17);
        for (const core::TermInfo& t : core::kTerms) csv << "," << (core::contains(s.terms, t.term) ? "1" : "0");
        csv << "," << format_general(s.progress, 6) << "\n";
      }
      if (tty) {
        char line[200];
        std::snprintf(line, sizeof line, "\r%s %3.0f%% t=%.3f s H=%.4f kappa=%.3g terms=%s peak|tau|=%.1f N*m   ",
                      s.job_id.c_str(), v.progress * 100, v.sim_time, v.h, v.kappa,
                      term_letters(v.terms).c_str(), v.peak_tau);
        err << line << std::flush;
      }
    }
    for (const dds::StatusRecord& st : sub->take_statuses()) {
      if (!o.job_id.empty() && st.job_id != o.job_id) continue;
      JobView& v = views[st.job_id];
      if (!st.impacts.empty()) v.first_impact = std::min(v.first_impact, st.impacts.front().time);
      if (st.state_name.empty()) continue;  // an impact-only update
      v.state = st.state_name;
      if (!st.finished || ending.count(st.job_id)) continue;
      if (o.job_id.empty() && !o.include_finished && st.wall_time_ns < started_ns) continue;
      ending[st.job_id] = {st, std::chrono::steady_clock::now()};
    }
    // A job has ended once its last states are in (reliable), or after a
    // grace period (best effort, or a subscriber that joined late).
    for (auto it = ending.begin(); it != ending.end();) {
      const JobView& v = views[it->first];
      const bool complete = v.states >= it->second.first.states_published;
      // A subscriber that saw no state of the job at all most likely joined late.
      const auto grace = v.states == 0 ? std::chrono::milliseconds(300) : std::chrono::milliseconds(2000);
      const bool waited = std::chrono::steady_clock::now() - it->second.second > grace;
      if (!complete && !waited) {
        ++it;
        continue;
      }
      if (report_end(it->second.first)) return failed > 0 ? kExitJobFailed : kExitOk;
      it = ending.erase(it);
    }
  }
  // Interrupted before the end it waits for (a job, or --jobs of them): not
  // a success (review: `watch $id && next` went on after a Ctrl-C). Without
  // one (--all alone), an interrupt is how a watch ends.
  if (!o.job_id.empty() || o.jobs > 0) {
    if (tty) err << "\n";
    err << "impactctl watch: interrupted (signal " << g_interrupted.load() << ") before "
        << (o.job_id.empty() ? std::to_string(o.jobs) + " job(s) ended" : "job " + o.job_id + " ended") << "\n";
    return 128 + g_interrupted.load();
  }
  return failed > 0 ? kExitJobFailed : kExitOk;
}

}  // namespace impactsim::client
