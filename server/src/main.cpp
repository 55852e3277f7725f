// impactsim-server: the gRPC job server. `impactsim-server --help` lists
// every flag and its environment variable.
#include <CLI/CLI.hpp>
#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/grpcpp.h>
#include <grpcpp/health_check_service_interface.h>

#include <atomic>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <unistd.h>

#include <cerrno>
#include <charconv>
#include <cstring>
#include <sstream>
#include <thread>

#include "job_manager.hpp"
#include "live_publisher.hpp"
#include "job_store.hpp"
#include "live_hub.hpp"
#include "log.hpp"
#include "service.hpp"
#include "web_server.hpp"
#include "impactsim/schema/numbers.hpp"
#include "impactsim/schema/pem.hpp"

#ifdef IMPACTSIM_WITH_JEMALLOC
// jemalloc's options for this executable (read before main; MALLOC_CONF in
// the environment overrides them, MALLOC_CONF=thp:default for the system's
// setting). thp:always: the heap asks for transparent huge pages. A
// finished result stays in the result cache, ~230 KB of memory new to the
// process for each job until the cache is full, and on this VM faulting in
// its 4 KiB pages took ~0.6 ms of a one-client job's 3.3 ms (one fault per
// 2 MiB: the job's run phase 1.40 → 0.74 ms at the median). The price is
// RSS: hostile_bench's server peaked at 210 MiB instead of 162 alone, 320
// instead of 253 in all (2026-12-22; docs/benchmarks.md).
extern "C" {
const char* malloc_conf = "thp:always";
}
#endif

namespace {

// Sync threads for unary calls in progress at once (the streams take none).
constexpr int kUnaryThreads = 64;

// An unsigned option's value: digits alone, within 64 bits. CLI11 reads
// "-1" into an unsigned option as 2^64 - 1, so --queue-capacity -1 was a
// queue without a bound and --retain-jobs -1 no count (found 2026-12-25):
// refused by name, as is a number past 2^64 - 1 (CLI11 would saturate it).
const CLI::Validator kWholeNumber(
    [](std::string& text) -> std::string {
      std::uint64_t v = 0;
      if (impactsim::schema::parse_unsigned(text, v)) return "";
      return "must be a whole number in 0..18446744073709551615, got '" + text + "'";
    },
    "");

// SIGTERM/SIGINT → a byte on this pipe; the shutdown thread reads it. (A
// handler works whichever thread the signal lands on, including threads that
// libraries start before main.)
int g_signal_pipe[2] = {-1, -1};

extern "C" void on_signal(int sig) {
  const char byte = static_cast<char>(sig);
  const ssize_t n = write(g_signal_pipe[1], &byte, 1);
  (void)n;
}

std::string read_file(const std::string& path, std::string& error) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec)) {
    error = "cannot read " + path + ": it is a directory";
    return {};
  }
  errno = 0;
  std::ifstream in(path);
  if (!in) {
    error = "cannot read " + path + (errno ? std::string(": ") + std::strerror(errno) : "");
    return {};
  }
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// A duration for the log, as iostreams' default would print it ("10", "0.5")
// whatever the locale.
std::string seconds(double s) {
  char buf[32];
  const auto end = std::to_chars(buf, buf + sizeof buf, s, std::chars_format::general, 6).ptr;
  return std::string(buf, end);
}

// Written whole or not at all (a test polls for it).
void write_port_file(const std::string& path, int port) {
  const std::string tmp = path + ".tmp";
  std::ofstream(tmp) << port << "\n";
  std::rename(tmp.c_str(), path.c_str());
}

}  // namespace

int main(int argc, char** argv) {
  using namespace impactsim::server;
  CLI::App app{"impactsim-server: runs impactsim scenarios submitted over gRPC "
               "(impactsim.v1.Simulation), with a persistent job store (SQLite, or PostgreSQL shared by replicas)."};
  std::string listen = "127.0.0.1:50051";
  JobManagerOptions opts;
  std::string store_path = "impactsim-data/jobs.db";
  std::string on_restart = "requeue";
  double statement_timeout = JobStore::kStatementTimeoutSeconds;
  double grace = 10.0;
  double shutdown_deadline = 5.0;
  int max_message = 16 << 20;
  int max_request = 1 << 20;
  std::string tls_cert, tls_key, tls_client_ca, token, token_file, port_file, log_level = "info";
  impactsim::dds::Options dds_opts;
  bool no_dds = false;
  std::string dds_reliability = "reliable";
  double max_sweep_points = static_cast<double>(opts.limits.max_sweep_points);
  double max_eval_states = static_cast<double>(opts.limits.max_eval_states);

  app.add_option("--listen", listen,
                 "Address to listen on. Loopback by default; anything else only when given here")
      ->envname("IMPACTSIM_LISTEN")->capture_default_str();
  app.add_option("--workers", opts.workers, "Simulation worker threads (0: one per hardware thread)")
      ->envname("IMPACTSIM_WORKERS")->capture_default_str();
  app.add_option("--queue-capacity", opts.queue_capacity,
                 "Jobs that may wait in the queue; beyond it SubmitScenario fails RESOURCE_EXHAUSTED")
      ->envname("IMPACTSIM_QUEUE_CAPACITY")->capture_default_str()->check(kWholeNumber);
  app.add_option("--max-duration", opts.limits.max_duration, "Longest simulated time per job, s")
      ->envname("IMPACTSIM_MAX_DURATION")->capture_default_str();
  app.add_option("--max-steps", opts.limits.max_steps, "Most control periods per job")
      ->envname("IMPACTSIM_MAX_STEPS")->capture_default_str();
  app.add_option("--max-samples", opts.limits.max_samples, "Most stored samples per job")
      ->envname("IMPACTSIM_MAX_SAMPLES")->capture_default_str();
  app.add_option("--max-sweep-points", max_sweep_points, "Most grid points per sweep")
      ->envname("IMPACTSIM_MAX_SWEEP_POINTS")->capture_default_str();
  app.add_option("--max-eval-states", max_eval_states, "Most states per EvaluateState request")
      ->envname("IMPACTSIM_MAX_EVAL_STATES")->capture_default_str();
  app.add_option("--max-result-bytes", opts.limits.max_result_bytes, "Largest stored result per job, bytes (estimated from its samples)")
      ->envname("IMPACTSIM_MAX_RESULT_BYTES")->capture_default_str();
  app.add_option("--max-scenario-bytes", opts.limits.max_scenario_bytes, "Largest scenario, serialized bytes")
      ->envname("IMPACTSIM_MAX_SCENARIO_BYTES")->capture_default_str();
  app.add_option("--max-job-seconds", opts.max_job_seconds,
                 "Longest wall time of one job, s; over it the job ends FAILED (time limit) with its partial result (0: none)")
      ->envname("IMPACTSIM_MAX_JOB_SECONDS")->capture_default_str()->check(CLI::NonNegativeNumber);
  app.add_option("--store-statement-timeout", statement_timeout,
                 "With a PostgreSQL store: the longest one statement may take, s (held up by a lock or an "
                 "overloaded database); past it the call fails UNAVAILABLE. 0: none. A URI with options= of "
                 "its own replaces it")
      ->envname("IMPACTSIM_STORE_STATEMENT_TIMEOUT")->capture_default_str()->check(CLI::Range(0.0, 86400.0));
  app.add_option("--lease-seconds", opts.lease_seconds,
                 "With a PostgreSQL store (replicas): how long a claimed job stays this replica's without a "
                 "renewal; a replica that dies has its running jobs re-queued by the others after this")
      ->envname("IMPACTSIM_LEASE_SECONDS")->capture_default_str()->check(CLI::Range(0.5, 3600.0));
  app.add_option("--max-paced-workers", opts.max_paced_workers,
                 "Most workers running paced jobs (stream.realtime_factor) at once (0: half the workers, at least 1)")
      ->envname("IMPACTSIM_MAX_PACED_WORKERS")->capture_default_str()->check(CLI::NonNegativeNumber);
  app.add_option("--result-cache-bytes", opts.result_cache_bytes,
                 "Finished results kept in memory once persisted, at most this many bytes; older ones are read back from the store")
      ->envname("IMPACTSIM_RESULT_CACHE_BYTES")->capture_default_str()->check(kWholeNumber);
  app.add_option("--sweep-page-bytes", opts.sweep_page_bytes,
                 "GetSweep with include_jobs: about this many bytes of finished jobs per response (1 KiB to 2 MiB)")
      ->envname("IMPACTSIM_SWEEP_PAGE_BYTES")->capture_default_str()->check(CLI::Range(1024.0, 2097152.0));
  app.add_option("--retain-seconds", opts.retain_seconds,
                 "Finished jobs and their results are deleted this long after they finished, s (0: kept for ever; "
                 "at most 1e10, ~317 years)")
      ->envname("IMPACTSIM_RETAIN_SECONDS")->capture_default_str()
      ->check(CLI::Validator(
          [](std::string& text) -> std::string {
            // PostgreSQL's cutoff, now() - the interval, is out of range
            // past ~2e11 s (review: 1e12 stopped every retention, --retain-bytes too).
            char* end = nullptr;
            const double v = std::strtod(text.c_str(), &end);
            if (end == text.c_str() || *end != '\0' || !(v >= 0.0 && v <= 1e10))
              return "must be a number of seconds in 0..1e10 (0: kept for ever), got '" + text + "'";
            return "";
          },
          "SECONDS"));
  app.add_option("--retain-bytes", opts.retain_bytes,
                 "Finished jobs are deleted, oldest first, while their stored results take more than this, "
                 "bytes (0: no limit)")
      ->envname("IMPACTSIM_RETAIN_BYTES")->capture_default_str()->check(kWholeNumber);
  app.add_option("--retain-jobs", opts.retain_jobs,
                 "Finished jobs are deleted, oldest first, while more than this many are kept: the bound on "
                 "their records' memory, ~3-10 KB each (0: no limit)")
      ->envname("IMPACTSIM_RETAIN_JOBS")->capture_default_str()->check(kWholeNumber);
  app.add_option("--max-streams", opts.limits.max_streams,
                 "Most WatchJob/GetResult streams open at once; more get RESOURCE_EXHAUSTED")
      ->envname("IMPACTSIM_MAX_STREAMS")->capture_default_str()->check(CLI::PositiveNumber);
  app.add_option("--max-walls", opts.limits.max_walls, "Most walls per scenario")
      ->envname("IMPACTSIM_MAX_WALLS")->capture_default_str()->check(kWholeNumber);
  app.add_option("--max-name-bytes", opts.limits.max_name_bytes, "Longest scenario name or sweep axis path, bytes")
      ->envname("IMPACTSIM_MAX_NAME_BYTES")->capture_default_str()->check(kWholeNumber);
  app.add_option("--max-issues", opts.limits.max_issues, "Most problems listed in one rejection")
      ->envname("IMPACTSIM_MAX_ISSUES")->capture_default_str()->check(CLI::PositiveNumber);
  app.add_option("--max-paced-seconds", opts.limits.max_paced_seconds,
                 "Longest wall time a paced job (stream.realtime_factor) may take, s")
      ->envname("IMPACTSIM_MAX_PACED_SECONDS")->capture_default_str();
  app.add_option("--max-request-bytes", max_request,
                 "Largest request message, bytes: gRPC parses a request whole before any check, at up to "
                 "~50x its size in memory (empty repeated messages), so this bounds what one request can cost")
      ->envname("IMPACTSIM_MAX_REQUEST_BYTES")->capture_default_str()->check(CLI::PositiveNumber);
  app.add_option("--max-message-bytes", max_message, "Largest response message (and request, if smaller than --max-request-bytes), bytes")
      ->envname("IMPACTSIM_MAX_MESSAGE_BYTES")->capture_default_str();
  app.add_option("--store", store_path,
                 "Job store: a SQLite file (its directory is created) or :memory:, or a PostgreSQL URI "
                 "postgresql://USER@HOST:PORT/DB that any number of replicas share (the password from "
                 "PGPASSWORD or a password file, never in the URI)")
      ->envname("IMPACTSIM_STORE")->capture_default_str();
  app.add_option("--max-interrupted-runs", opts.max_interrupted_runs,
                 "A job whose server (or replica) stopped while it ran this many times ends FAILED instead of "
                 "running again")
      ->envname("IMPACTSIM_MAX_INTERRUPTED_RUNS")->capture_default_str()->check(CLI::Range(1, 1000));
  app.add_option("--on-restart", on_restart,
                 "What happens to jobs found QUEUED or RUNNING at start: requeue, or fail "
                 "(FAILED, error 'interrupted')")
      ->envname("IMPACTSIM_ON_RESTART")->check(CLI::IsMember({"requeue", "fail"}))->capture_default_str();
  app.add_option("--shutdown-deadline", shutdown_deadline,
                 "After the drain, the longest the server waits for open calls before it exits anyway, s")
      ->envname("IMPACTSIM_SHUTDOWN_DEADLINE")->capture_default_str()->check(CLI::PositiveNumber);
  app.add_option("--grace-period", grace,
                 "On SIGTERM/SIGINT: seconds running jobs get to finish before they are cancelled")
      ->envname("IMPACTSIM_GRACE_PERIOD")->capture_default_str();
  app.add_option("--tls-cert", tls_cert, "PEM server certificate (enables TLS, with --tls-key)")
      ->envname("IMPACTSIM_TLS_CERT");
  app.add_option("--tls-key", tls_key, "PEM private key of --tls-cert")->envname("IMPACTSIM_TLS_KEY");
  app.add_option("--tls-client-ca", tls_client_ca,
                 "PEM CA bundle: clients must present a certificate it signed (mTLS)")
      ->envname("IMPACTSIM_TLS_CLIENT_CA");
  app.add_option("--token", token,
                 "Bearer token every Simulation RPC must carry (UNAUTHENTICATED otherwise); "
                 "health checks need none")
      ->envname("IMPACTSIM_TOKEN");
  app.add_option("--token-file", token_file, "Read the token from this file instead")
      ->envname("IMPACTSIM_TOKEN_FILE");
  app.add_option("--port-file", port_file,
                 "Write the bound port here once serving (useful with --listen 127.0.0.1:0)");
  std::string http_listen, http_port_file;
  LiveHubOptions hub_opts;
  app.add_option("--http", http_listen,
                 "Serve the live view in the browser on this host:port (off unless given; "
                 "the token and TLS of the gRPC API apply)")
      ->envname("IMPACTSIM_HTTP");
  app.add_option("--http-port-file", http_port_file,
                 "Write the web view's bound port here once serving (useful with --http 127.0.0.1:0)");
  app.add_option("--http-max-streams", hub_opts.max_subscribers,
                 "Most live-view event streams open at once; more get HTTP 503")
      ->envname("IMPACTSIM_HTTP_MAX_STREAMS")->capture_default_str()->check(CLI::Range(1, 1024));
  app.add_option("--http-queue-depth", hub_opts.queue_depth,
                 "Live-view events waiting per stream; past it the oldest states are dropped (and counted)")
      ->envname("IMPACTSIM_HTTP_QUEUE_DEPTH")->capture_default_str()->check(CLI::Range(16, 1000000));
  app.add_flag("--no-dds", no_dds, "Do not publish live state over DDS")->envname("IMPACTSIM_NO_DDS");
  app.add_option("--dds-domain", dds_opts.domain, "DDS domain id of the live-state topics")
      ->envname("IMPACTSIM_DDS_DOMAIN")->check(CLI::Range(0, 232))->capture_default_str();
  app.add_option("--dds-state-reliability", dds_reliability,
                 "QoS of the joint-state topics: reliable or best_effort (job status is always reliable)")
      ->envname("IMPACTSIM_DDS_STATE_RELIABILITY")->check(CLI::IsMember({"reliable", "best_effort"}))
      ->capture_default_str();
  bool no_dds_ros = false;
  app.add_flag("--no-dds-ros", no_dds_ros,
               "Do not mirror joint states to the ROS 2 topic rt/impactsim/joint_states")
      ->envname("IMPACTSIM_NO_DDS_ROS");
  app.add_option("--dds-state-depth", dds_opts.state_depth,
                 "KEEP_LAST depth of the joint-state writers, per job (samples a slow reader may lag)")
      ->envname("IMPACTSIM_DDS_STATE_DEPTH")->check(CLI::Range(1, 1000000))->capture_default_str();
  app.add_option("--dds-finished-statuses", dds_opts.finished_statuses,
                 "Finished jobs whose last status the job-status writer keeps for late-joining readers "
                 "(every unfinished job's is kept); older ones are unregistered, which bounds the writer's memory")
      ->envname("IMPACTSIM_DDS_FINISHED_STATUSES")->check(CLI::Range(0, 1000000))->capture_default_str();
  app.add_option("--log-level", log_level,
                 "error, warn, info or debug: the messages of this level and of the levels before it")
      ->check(CLI::IsMember(log_level_names()))->envname("IMPACTSIM_LOG_LEVEL")
      ->capture_default_str();
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    // --help and --version exit 0; every usage error 2 (CLI11's own codes,
    // 105 for a value out of range, said nothing to a script).
    return app.exit(e) == 0 ? 0 : 2;
  }
  const Logger log(parse_log_level(log_level).value_or(LogLevel::info));
  opts.log = &log;
  opts.on_restart = on_restart == "fail" ? OnRestart::fail : OnRestart::requeue;
  opts.limits.max_sweep_points = static_cast<std::size_t>(max_sweep_points);
  opts.limits.max_eval_states = static_cast<std::size_t>(max_eval_states);
  opts.limits.max_reply_bytes = max_message;

  std::string error;
  if (!token_file.empty()) {
    token = read_file(token_file, error);
    while (!token.empty() && (token.back() == '\n' || token.back() == '\r')) token.pop_back();
    if (!error.empty() || token.empty()) {
      log.error("--token-file: " + (error.empty() ? "empty file" : error));
      return 2;
    }
  }
  // TLS: --tls-cert with --tls-key, and --tls-client-ca (mTLS) only on top of
  // them. An incomplete set or an unusable file is a usage error, never a
  // plaintext server.
  std::shared_ptr<grpc::ServerCredentials> creds = grpc::InsecureServerCredentials();
  if (tls_cert.empty() != tls_key.empty()) {
    log.error(std::string("--tls-cert and --tls-key go together: ") +
              (tls_cert.empty() ? "--tls-key is given without --tls-cert" : "--tls-cert is given without --tls-key"));
    return 2;
  }
  if (!tls_client_ca.empty() && tls_cert.empty()) {
    log.error("--tls-client-ca needs --tls-cert and --tls-key: clients are asked for certificates "
              "only over TLS");
    return 2;
  }
  if (!tls_cert.empty()) {
    grpc::SslServerCredentialsOptions ssl;
    std::string cert, key;
    if (!impactsim::schema::read_pem("--tls-cert", tls_cert, impactsim::schema::Pem::certificate, cert, error) ||
        !impactsim::schema::read_pem("--tls-key", tls_key, impactsim::schema::Pem::private_key, key, error) ||
        (!tls_client_ca.empty() &&
         !impactsim::schema::read_pem("--tls-client-ca", tls_client_ca, impactsim::schema::Pem::certificate, ssl.pem_root_certs, error))) {
      log.error(error);
      return 2;
    }
    ssl.pem_key_cert_pairs.push_back({key, cert});
    if (!tls_client_ca.empty())
      ssl.client_certificate_request = GRPC_SSL_REQUEST_AND_REQUIRE_CLIENT_CERTIFICATE_AND_VERIFY;
    creds = grpc::SslServerCredentials(ssl);
  }

  // A write past the process's file size limit (RLIMIT_FSIZE) fails with
  // EFBIG, which the store reports and the job's submitter gets (a full
  // store: INTERNAL, naming the file), instead of SIGXFSZ ending the server.
  signal(SIGXFSZ, SIG_IGN);
  std::unique_ptr<JobStore> store = JobStore::open(store_path, error, statement_timeout);
  if (!store) {
    log.error(error);
    return 1;
  }

  if (pipe(g_signal_pipe) != 0) {
    log.error("cannot create the signal pipe");
    return 1;
  }
  struct sigaction action {};
  action.sa_handler = on_signal;
  sigemptyset(&action.sa_mask);
  action.sa_flags = SA_RESTART;
  sigaction(SIGTERM, &action, nullptr);
  sigaction(SIGINT, &action, nullptr);
  signal(SIGPIPE, SIG_IGN);

  // Live state: one publisher feeding every sink, DDS (one participant for
  // the whole server, loopback unless CYCLONEDDS_URI says otherwise) and the
  // web view's hub.
  std::vector<std::shared_ptr<LiveSink>> sinks;
  if (!no_dds) {
    dds_opts.best_effort_state = dds_reliability == "best_effort";
    dds_opts.ros_writer = !no_dds_ros;
    auto publisher = impactsim::dds::Publisher::create(dds_opts, error);
    if (!publisher) {
      log.error("DDS cannot start (" + error + ", with " + impactsim::dds::config_source() +
                "); fix it or pass --no-dds");
      return 1;
    }
    sinks.push_back(std::make_shared<DdsSink>(std::move(publisher)));
  }
  std::shared_ptr<LiveHub> hub;
  if (!http_listen.empty()) {
    hub = std::make_shared<LiveHub>(hub_opts);
    sinks.push_back(hub);
  }
  std::unique_ptr<LivePublisher> live;
  if (!sinks.empty()) live = std::make_unique<LivePublisher>(std::move(sinks));
  JobManager jobs(*store, opts, live.get());
  const std::string loaded = jobs.start();
  SimulationService service(jobs, token, opts.limits, &log);

  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  int port = 0;
  builder.AddListeningPort(listen, creds, &port);
  // Exclusive: gRPC sets SO_REUSEPORT by default, which lets a second server
  // bind the same address and take a share of its connections.
  builder.AddChannelArgument(GRPC_ARG_ALLOW_REUSEPORT, 0);
  builder.RegisterService(&service);
  builder.SetMaxReceiveMessageSize(std::min(max_message, max_request));
  builder.SetMaxSendMessageSize(max_message);
  // Unary calls take a sync thread each while they run; the streams take
  // none (the callback API and the streams' pump), however many are open.
  grpc::ResourceQuota quota("impactsim-server");
  quota.SetMaxThreads(kUnaryThreads);
  builder.SetResourceQuota(quota);
  std::unique_ptr<grpc::Server> server = builder.BuildAndStart();
  if (!server || port == 0) {
    log.error("cannot listen on " + listen + " (in use by another process, or not an address of this machine)");
    jobs.drain(std::chrono::milliseconds(0));  // a replica's claimed jobs go back to the queue
    return 1;
  }
  std::unique_ptr<WebServer> web;
  if (hub) {
    web = std::make_unique<WebServer>(jobs, *hub, WebOptions{http_listen, token, tls_cert, tls_key, tls_client_ca});
    if (!web->start(error)) {
      log.error(error);
      server->Shutdown();
      jobs.drain(std::chrono::milliseconds(0));
      return 1;
    }
  }
  server->GetHealthCheckService()->SetServingStatus(true);
  log.info(loaded);
  log.info("listening on " + listen.substr(0, listen.rfind(':')) + ":" + std::to_string(port) +
           (tls_cert.empty() ? "" : tls_client_ca.empty() ? " (TLS)" : " (mTLS)") +
           (token.empty() ? "" : " (token required)") + ", store " + store->describe());
  if (web) {
    std::string host;
    int unused = 0;
    split_host_port(http_listen, host, unused);
    log.info(std::string("live view on ") + (web->tls() ? "https" : "http") + "://" +
             (host.find(':') != std::string::npos ? "[" + host + "]" : host) + ":" + std::to_string(web->port()) +
             "/" + (token.empty() ? "" : " (token required: open /?token=<token> once)"));
  }
  for (const auto& [what, address] : {std::pair<std::string, std::string>{"--listen", listen}, {"--http", http_listen}})
    if (!address.empty() && token.empty() && !is_loopback_address(address))
      log.warn(what + " " + address + " is reachable from other machines and no --token is set: anyone who "
               "can reach it can submit and read jobs");
  log.info("live state " + (!no_dds ? "on DDS domain " + std::to_string(dds_opts.domain) + " with " +
                                       impactsim::dds::config_source()
                                 : std::string("off (--no-dds)")));
  if (log.enabled(LogLevel::debug)) {
    std::ostringstream limits;
    limits.imbue(std::locale::classic());
    limits << "limits: queue " << opts.queue_capacity << ", duration " << opts.limits.max_duration
           << " s, steps " << opts.limits.max_steps << ", samples " << opts.limits.max_samples
           << ", sweep points " << opts.limits.max_sweep_points << ", states " << opts.limits.max_eval_states
           << ", result " << opts.limits.max_result_bytes << " B, scenario " << opts.limits.max_scenario_bytes
           << " B, walls " << opts.limits.max_walls << ", issues " << opts.limits.max_issues
           << ", paced " << opts.limits.max_paced_seconds << " s, message " << max_message
           << " B; grace period " << grace << " s; on restart " << on_restart << ", at most "
           << opts.max_interrupted_runs << " interrupted run(s)";
    log.debug(limits.str());
  }
  if (web && !http_port_file.empty()) write_port_file(http_port_file, web->port());
  if (!port_file.empty()) write_port_file(port_file, port);

  static std::atomic<bool> stopped{false};
  std::thread waiter([&] {
    char byte = 0;
    while (read(g_signal_pipe[0], &byte, 1) < 0 && errno == EINTR) {
    }
    const int sig = byte;
    log.info("signal " + std::to_string(sig) + ", draining (grace " + seconds(grace) + " s)");
    server->GetHealthCheckService()->SetServingStatus(false);
    // Ends the event streams and closes every view connection (a stream
    // ends within its 1 s wait for events): on a thread of its own, beside
    // the drain, and bounded by the deadline below like every open call.
    std::thread web_stop;
    if (web) web_stop = std::thread([&web] { web->stop(); });
    jobs.drain(std::chrono::milliseconds(static_cast<long long>(grace * 1000)));  // the store is flushed
    // A hard deadline: gRPC's Shutdown waits for every open call, and a
    // client that stops reading a long reply would hold it for as long as
    // it likes. Everything is persisted by now, so exiting loses nothing.
    std::thread([deadline = shutdown_deadline, &log] {
      std::this_thread::sleep_for(std::chrono::duration<double>(deadline));
      if (stopped.load()) return;
      log.warn("shutdown took longer than --shutdown-deadline (" + seconds(deadline) +
               " s): exiting with calls still open (every job and result is persisted)");
      std::_Exit(0);
    }).detach();
    server->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(2));
    if (web_stop.joinable()) web_stop.join();
  });
  server->Wait();
  waiter.join();
  stopped = true;
  log.info("stopped");
  return 0;
}
