#include "impactsim/dds/live_state.hpp"

#include <dds/dds.h>

#include <cstdlib>
#include <cstring>
#include <algorithm>
#include <atomic>
#include <condition_variable>
#include <deque>
#include <map>
#include <mutex>
#include <set>
#include <thread>
#include <unordered_map>
#include <unordered_set>

#include "impactsim_live.h"
#include "loopback_config.h"  // kLoopbackConfigXml, from deploy/dds/cyclonedds-loopback.xml
#include "ros2_joint_state.h"

namespace impactsim::dds {

namespace {

std::string dds_error(const char* what, dds_return_t rc) {
  return std::string(what) + ": " + dds_strretcode(rc);
}

// The domain entity, created once per process with the loopback
// configuration unless CYCLONEDDS_URI is set.
dds_entity_t participant(int domain, std::string& error) {
  static std::mutex mutex;
  static std::set<int> configured;  // domains created here with the loopback configuration
  std::lock_guard<std::mutex> lock(mutex);
  const char* uri = std::getenv("CYCLONEDDS_URI");
  if ((uri == nullptr || *uri == '\0') && configured.count(domain) == 0) {
    const dds_entity_t d = dds_create_domain(static_cast<dds_domainid_t>(domain), loopback_config());
    if (d < 0) {
      error = dds_error("cannot create the DDS domain with the loopback configuration", d);
      return d;
    }
    configured.insert(domain);
  }
  const dds_entity_t p = dds_create_participant(static_cast<dds_domainid_t>(domain), nullptr, nullptr);
  if (p < 0) error = dds_error("cannot create a DDS participant", p);
  return p;
}

dds_qos_t* state_qos(const Options& o, bool writer) {
  dds_qos_t* q = dds_create_qos();
  dds_qset_reliability(q, o.best_effort_state ? DDS_RELIABILITY_BEST_EFFORT : DDS_RELIABILITY_RELIABLE,
                       DDS_MSECS(100));
  dds_qset_durability(q, DDS_DURABILITY_VOLATILE);
  // KEEP_LAST: a lagging reader never blocks a write. Cyclone then bounds the
  // writer's history only per instance (one per job, unregistered at its
  // end) and frees a sample once every reader has acknowledged it; readers
  // acknowledge only when asked, and a KEEP_LAST writer asks only after a
  // pause, so the loopback configuration sets Internal/HeartbeatInterval to
  // ask with every write (deploy/dds/cyclonedds-loopback.xml). Without it a
  // busy server kept every state it ever wrote.
  if (writer) {
    dds_qset_history(q, DDS_HISTORY_KEEP_LAST, o.state_depth);
  } else {
    dds_qset_history(q, DDS_HISTORY_KEEP_ALL, 0);
  }
  return q;
}

dds_qos_t* status_qos() {
  dds_qos_t* q = dds_create_qos();
  dds_qset_reliability(q, DDS_RELIABILITY_RELIABLE, DDS_SECS(1));
  dds_qset_durability(q, DDS_DURABILITY_TRANSIENT_LOCAL);
  dds_qset_history(q, DDS_HISTORY_KEEP_LAST, 1);  // the latest status of each job
  // What a late joiner gets: the latest sample of every instance.
  dds_qset_durability_service(q, 0, DDS_HISTORY_KEEP_LAST, 1, DDS_LENGTH_UNLIMITED,
                              DDS_LENGTH_UNLIMITED, DDS_LENGTH_UNLIMITED);
  return q;
}


// A sequence over the vector's own doubles: dds_write reads them and keeps
// nothing (_release false), so nothing is copied.
template <typename V>
dds_sequence_double seq_of(const V& v, int n) {
  dds_sequence_double s;
  s._maximum = s._length = static_cast<uint32_t>(n);
  s._buffer = const_cast<double*>(v.data());
  s._release = false;
  return s;
}

// The readers a writer is matched with, kept by Cyclone's listener thread.
void on_publication_matched(dds_entity_t, const dds_publication_matched_status_t status, void* arg) {
  static_cast<std::atomic<int>*>(arg)->store(static_cast<int>(status.current_count), std::memory_order_relaxed);
}

// A writer whose matched readers are counted into `matched`.
dds_entity_t counted_writer(dds_entity_t participant, dds_entity_t topic, const dds_qos_t* qos,
                            std::atomic<int>& matched) {
  dds_listener_t* l = dds_create_listener(&matched);
  dds_lset_publication_matched(l, on_publication_matched);
  // The listener is in place before the writer matches any reader, so every
  // match, the first included, goes through it (a status read here could
  // overwrite a newer count with an older one).
  const dds_entity_t w = dds_create_writer(participant, topic, qos, l);
  dds_delete_listener(l);
  return w;
}

// The status writer's matched readers, and the wake-up of the thread that
// writes the statuses held while there were none: the first reader to match
// wakes it (the listener's own thread writes nothing).
struct StatusMatch {
  std::atomic<int> readers{0};
  std::mutex mu;
  std::condition_variable cv;
  bool wanted = false, stopping = false;
};

void on_status_matched(dds_entity_t, const dds_publication_matched_status_t status, void* arg) {
  auto* m = static_cast<StatusMatch*>(arg);
  m->readers.store(static_cast<int>(status.current_count));
  if (status.current_count <= 0) return;
  {
    std::lock_guard<std::mutex> lock(m->mu);
    m->wanted = true;
  }
  m->cv.notify_one();
}

std::vector<double> vec_of(const dds_sequence_double& s) {
  return std::vector<double>(s._buffer, s._buffer + s._length);
}

struct Topics {
  dds_entity_t state = 0, status = 0, ros = 0;
};

bool create_topics(dds_entity_t participant, Topics& t, std::string& error) {
  t.state = dds_create_topic(participant, &impactsim_dds_JointState_desc, kStateTopic, nullptr, nullptr);
  t.status = dds_create_topic(participant, &impactsim_dds_JobStatus_desc, kStatusTopic, nullptr, nullptr);
  t.ros = dds_create_topic(participant, &sensor_msgs_msg_dds__JointState__desc, kRosStateTopic, nullptr, nullptr);
  for (dds_entity_t e : {t.state, t.status, t.ros}) {
    if (e < 0) {
      error = dds_error("cannot create the DDS topics", e);
      return false;
    }
  }
  return true;
}

}  // namespace

const char* loopback_config() { return kLoopbackConfigXml; }

std::string config_source() {
  const char* uri = std::getenv("CYCLONEDDS_URI");
  return uri && *uri ? std::string("CYCLONEDDS_URI=") + uri : "the loopback configuration (deploy/dds/cyclonedds-loopback.xml)";
}

std::int64_t now_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

// ---------------------------------------------------------------- publisher

struct Publisher::Impl {
  dds_entity_t participant = 0, state = 0, status = 0, ros = 0;
  // Readers matched with the state and the ROS 2 writers. Both topics are
  // VOLATILE: a state written while no reader is matched reaches no one, now
  // or later, so it is not written at all (issue 13: the mirror costs
  // nothing while no ROS 2 node listens).
  std::atomic<int> state_readers{0}, ros_readers{0};
  std::atomic<std::int64_t> state_writes{0}, ros_writes{0}, status_writes{0};
  // The status topic is TRANSIENT_LOCAL: a late joiner gets the latest
  // status of every job the writer keeps. While no reader is matched, the
  // statuses wait here instead of in the writer (the latest of each job,
  // within the same bound), and are written when a reader matches: with
  // nobody listening, a sweep's statuses cost no DDS write (~5 % of a
  // summaries sweep's server CPU went to them) and a late joiner sees
  // what it saw before.
  StatusMatch match;
  // Finished jobs whose status is kept, oldest first
  // (Options::finished_statuses), and every job a status is kept of.
  struct Kept {
    bool finished = false;   // its finished status is counted in `finished`
    bool in_writer = false;  // a status of it was written: its instance is registered
  };
  std::mutex status_mu;
  std::deque<std::string> finished;
  std::size_t finished_limit = 1024;
  std::unordered_map<std::string, Kept> kept;
  // The statuses not written yet, the latest per job, in the order their
  // jobs first came (under status_mu).
  struct Unsent {
    std::uint64_t order;
    StatusRecord status;
  };
  std::unordered_map<std::string, Unsent> unsent;
  std::map<std::uint64_t, std::string> unsent_order;
  std::uint64_t next_order = 0;
  // Writes what is unsent when a reader matches, whether or not another
  // status comes.
  std::thread flusher;
  // Jobs with a state instance (a state written): end_states() unregisters
  // those alone, not a lookup per job that never had one (a sweep's points
  // while nobody reads states).
  std::mutex states_mu;
  std::unordered_set<std::string> with_states;
  // "joint1" … "joint32", built once: ROS 2 JointState names.
  std::vector<std::string> names;
  std::vector<char*> name_ptrs;
  // The null-space terms in bit order, sent with every status.
  std::vector<std::string> term_names;
  std::vector<char*> term_name_ptrs;
  Impl() {
    for (int i = 0; i < core::kMaxJoints; ++i) names.push_back("joint" + std::to_string(i + 1));
    for (auto& n : names) name_ptrs.push_back(n.data());
    for (const core::TermInfo& t : core::kTerms) term_names.emplace_back(t.name);
    for (auto& n : term_names) term_name_ptrs.push_back(n.data());
  }
  ~Impl() {
    if (flusher.joinable()) {
      {
        std::lock_guard<std::mutex> lock(match.mu);
        match.stopping = true;
      }
      match.cv.notify_all();
      flusher.join();
    }
    {
      // What is held for a reader that matched just now, before the
      // flusher came to it: written, as it was before statuses were held
      // (delivered while the writer lingers at its deletion).
      std::lock_guard<std::mutex> lock(status_mu);
      if (status > 0 && match.readers.load() > 0) flush_unsent();
    }
    // No callback comes after this returns; one that came before the join
    // found the flusher gone, and only its mutex and condition (still here).
    if (participant > 0) dds_delete(participant);
  }

  void write_status(const StatusRecord& s);  // under status_mu
  void flush_unsent();                        // under status_mu
  void keep(const StatusRecord& s, bool written);  // under status_mu
  void flush_loop();
};

void Publisher::Impl::flush_loop() {
  std::unique_lock<std::mutex> lock(match.mu);
  while (true) {
    match.cv.wait(lock, [&] { return match.stopping || match.wanted; });
    if (match.stopping) return;
    match.wanted = false;
    lock.unlock();
    {
      std::lock_guard<std::mutex> status_lock(status_mu);
      if (match.readers.load() > 0) flush_unsent();
    }
    lock.lock();
  }
}

std::unique_ptr<Publisher> Publisher::create(const Options& o, std::string& error) {
  std::unique_ptr<Publisher> p(new Publisher());
  p->impl_ = std::make_unique<Impl>();
  Impl& d = *p->impl_;
  d.participant = participant(o.domain, error);
  if (d.participant < 0) return nullptr;
  Topics t;
  if (!create_topics(d.participant, t, error)) return nullptr;
  dds_qos_t* sq = state_qos(o, true);
  dds_qos_t* jq = status_qos();
  d.state = counted_writer(d.participant, t.state, sq, d.state_readers);
  d.ros = o.ros_writer ? counted_writer(d.participant, t.ros, sq, d.ros_readers) : 0;
  d.finished_limit = static_cast<std::size_t>(std::max(0, o.finished_statuses));
  d.flusher = std::thread([&d] { d.flush_loop(); });
  {
    // The listener is in place before the writer matches any reader.
    dds_listener_t* l = dds_create_listener(&d.match);
    dds_lset_publication_matched(l, on_status_matched);
    d.status = dds_create_writer(d.participant, t.status, jq, l);
    dds_delete_listener(l);
  }
  dds_delete_qos(sq);
  dds_delete_qos(jq);
  if (d.state < 0 || d.status < 0 || d.ros < 0) {
    error = dds_error("cannot create the DDS writers", d.state < 0 ? d.state : d.status < 0 ? d.status : d.ros);
    return nullptr;
  }
  return p;
}

Publisher::~Publisher() = default;

void Publisher::publish_state(const std::string& job_id, std::int64_t index, const core::Sample& s,
                              double progress) {
  const int n = static_cast<int>(s.theta.size());
  const bool to_state = impl_->state_readers.load(std::memory_order_relaxed) > 0;
  const bool to_ros = impl_->ros != 0 && impl_->ros_readers.load(std::memory_order_relaxed) > 0;
  if (!to_state && !to_ros) return;
  impactsim_dds_JointState msg{};
  msg.job_id = const_cast<char*>(job_id.c_str());
  msg.sample_index = index;
  msg.sim_time = s.t;
  msg.wall_time_ns = now_ns();
  msg.theta = seq_of(s.theta, n);
  msg.theta_dot = seq_of(s.theta_dot, n);
  msg.tau = seq_of(s.tau, n);
  msg.x[0] = s.x.x();
  msg.x[1] = s.x.y();
  msg.xdot[0] = s.xdot.x();
  msg.xdot[1] = s.xdot.y();
  msg.h = s.h;
  msg.kappa = s.kappa;
  msg.terms_added = s.terms;
  msg.progress = progress;
  if (to_state) {
    {
      // Recorded before the write. A job's end_states() comes after its last
      // state (the server publishes a job's finished status, which ends its
      // states, only once its run has returned): a state written after it
      // would make an instance that nothing unregisters.
      std::lock_guard<std::mutex> lock(impl_->states_mu);
      impl_->with_states.insert(job_id);
    }
    dds_write(impl_->state, &msg);
    impl_->state_writes.fetch_add(1, std::memory_order_relaxed);
  }
  if (!to_ros) return;

  // ROS 2 sensor_msgs/JointState: frame_id carries the job id.
  sensor_msgs_msg_dds__JointState_ ros{};
  ros.header.stamp.sec = static_cast<int32_t>(msg.wall_time_ns / 1000000000);
  ros.header.stamp.nanosec = static_cast<uint32_t>(msg.wall_time_ns % 1000000000);
  ros.header.frame_id = const_cast<char*>(job_id.c_str());
  ros.name._maximum = ros.name._length = static_cast<uint32_t>(n);
  ros.name._buffer = impl_->name_ptrs.data();
  ros.name._release = false;
  ros.position = msg.theta;
  ros.velocity = msg.theta_dot;
  ros.effort = msg.tau;
  dds_write(impl_->ros, &ros);
  impl_->ros_writes.fetch_add(1, std::memory_order_relaxed);
}

int Publisher::state_readers() const { return impl_->state_readers.load(std::memory_order_relaxed); }
int Publisher::ros_readers() const { return impl_->ros_readers.load(std::memory_order_relaxed); }
std::int64_t Publisher::state_writes() const { return impl_->state_writes.load(std::memory_order_relaxed); }
std::int64_t Publisher::ros_writes() const { return impl_->ros_writes.load(std::memory_order_relaxed); }

std::size_t Publisher::state_instances() const {
  std::lock_guard<std::mutex> lock(impl_->states_mu);
  return impl_->with_states.size();
}

void Publisher::end_states(const std::string& job_id) {
  {
    std::lock_guard<std::mutex> lock(impl_->states_mu);
    if (impl_->with_states.erase(job_id) == 0) return;  // no state of it was written
  }
  impactsim_dds_JointState key{};
  key.job_id = const_cast<char*>(job_id.c_str());
  dds_unregister_instance(impl_->state, &key);
}

void Publisher::publish_status(const StatusRecord& s) {
  Impl& d = *impl_;
  std::lock_guard<std::mutex> lock(d.status_mu);
  if (d.match.readers.load() <= 0) {
    auto [it, fresh] = d.unsent.try_emplace(s.job_id);
    if (fresh) {
      it->second.order = d.next_order++;
      d.unsent_order.emplace(it->second.order, s.job_id);
    }
    it->second.status = s;
    d.keep(s, false);
    return;
  }
  d.flush_unsent();  // first: a job's earlier status never comes after its later one
  d.write_status(s);
  d.keep(s, true);
}

std::int64_t Publisher::status_writes() const { return impl_->status_writes.load(std::memory_order_relaxed); }
int Publisher::status_readers() const { return impl_->match.readers.load(std::memory_order_relaxed); }

void Publisher::Impl::flush_unsent() {
  for (const auto& [order, job_id] : unsent_order) {
    const auto it = unsent.find(job_id);
    write_status(it->second.status);
    kept[job_id].in_writer = true;
  }
  unsent.clear();
  unsent_order.clear();
}

// Counts the job against the finished window; a job that falls out of it is
// dropped: its instance unregistered if a status of it was written (which
// drops that status from the writer's history), its unsent status if any.
void Publisher::Impl::keep(const StatusRecord& s, bool written) {
  Kept& job = kept[s.job_id];
  job.in_writer = job.in_writer || written;
  if (!s.finished || job.finished) return;
  job.finished = true;
  finished.push_back(s.job_id);
  while (finished.size() > finished_limit) {
    const std::string& id = finished.front();
    const auto k = kept.find(id);
    if (k->second.in_writer) {
      impactsim_dds_JobStatus key{};
      key.job_id = const_cast<char*>(id.c_str());
      dds_unregister_instance(status, &key);
    }
    if (const auto u = unsent.find(id); u != unsent.end()) {
      unsent_order.erase(u->second.order);
      unsent.erase(u);
    }
    kept.erase(k);
    finished.pop_front();
  }
}

// Under status_mu, so that a job's write and the unregistration that may
// drop it are never reordered.
void Publisher::Impl::write_status(const StatusRecord& s) {
  std::vector<impactsim_dds_ImpactInfo> impacts(s.impacts.size());
  for (std::size_t i = 0; i < s.impacts.size(); ++i)
    impacts[i] = {s.impacts[i].time, s.impacts[i].impulse, s.impacts[i].h, s.impacts[i].wall};
  std::vector<double> peaks = s.peak_abs_tau;
  impactsim_dds_JobStatus msg{};
  msg.job_id = const_cast<char*>(s.job_id.c_str());
  msg.state = s.state;
  msg.state_name = const_cast<char*>(s.state_name.c_str());
  msg.progress = s.progress;
  msg.sim_time = s.sim_time;
  msg.error = const_cast<char*>(s.error.c_str());
  msg.impacts._maximum = msg.impacts._length = static_cast<uint32_t>(impacts.size());
  msg.impacts._buffer = impacts.data();
  msg.impacts._release = false;
  msg.finished = s.finished;
  msg.end_reason = const_cast<char*>(s.end_reason.c_str());
  msg.has_impact = s.has_impact;
  msg.impact_time = s.impact_time;
  msg.impulse = s.impulse;
  msg.h_at_impact = s.h_at_impact;
  msg.peak_abs_tau._maximum = msg.peak_abs_tau._length = static_cast<uint32_t>(peaks.size());
  msg.peak_abs_tau._buffer = peaks.data();
  msg.peak_abs_tau._release = false;
  msg.wall_time_ns = s.wall_time_ns;
  msg.states_published = s.states_published;
  msg.term_names._maximum = msg.term_names._length = static_cast<uint32_t>(term_name_ptrs.size());
  msg.term_names._buffer = term_name_ptrs.data();
  msg.term_names._release = false;
  dds_write(status, &msg);
  status_writes.fetch_add(1, std::memory_order_relaxed);
}


// ---------------------------------------------------------------- subscriber

struct Subscriber::Impl {
  dds_entity_t participant = 0, state = 0, status = 0, ros = 0, waitset = 0;
  ~Impl() {
    if (participant > 0) dds_delete(participant);
  }
};

std::unique_ptr<Subscriber> Subscriber::create(const Options& o, std::string& error) {
  std::unique_ptr<Subscriber> s(new Subscriber());
  s->impl_ = std::make_unique<Impl>();
  Impl& d = *s->impl_;
  d.participant = participant(o.domain, error);
  if (d.participant < 0) return nullptr;
  Topics t;
  if (!create_topics(d.participant, t, error)) return nullptr;
  dds_qos_t* sq = state_qos(o, false);
  dds_qos_t* jq = status_qos();
  d.state = dds_create_reader(d.participant, t.state, sq, nullptr);
  d.ros = o.ros_reader ? dds_create_reader(d.participant, t.ros, sq, nullptr) : 0;
  d.status = dds_create_reader(d.participant, t.status, jq, nullptr);
  dds_delete_qos(sq);
  dds_delete_qos(jq);
  if (d.state < 0 || d.status < 0 || d.ros < 0) {
    error = dds_error("cannot create the DDS readers", d.state < 0 ? d.state : d.status < 0 ? d.status : d.ros);
    return nullptr;
  }
  d.waitset = dds_create_waitset(d.participant);
  for (dds_entity_t r : {d.state, d.status, d.ros}) {
    if (r == 0) continue;
    const dds_entity_t cond = dds_create_readcondition(r, DDS_ANY_STATE);
    dds_waitset_attach(d.waitset, cond, r);
  }
  return s;
}

Subscriber::~Subscriber() = default;

bool Subscriber::wait(std::chrono::milliseconds timeout) {
  dds_attach_t triggered[3];
  return dds_waitset_wait(impl_->waitset, triggered, 3, DDS_MSECS(timeout.count())) > 0;
}

int Subscriber::matched_publishers() const {
  dds_subscription_matched_status_t st{};
  dds_get_subscription_matched_status(impl_->state, &st);
  return static_cast<int>(st.current_count);
}

namespace {

template <typename T, typename F>
void take_all(dds_entity_t reader, F&& each) {
  constexpr int kBatch = 64;
  void* samples[kBatch] = {nullptr};
  dds_sample_info_t infos[kBatch];
  while (true) {
    const dds_return_t n = dds_take(reader, samples, infos, kBatch, kBatch);
    if (n <= 0) break;
    for (int i = 0; i < n; ++i)
      if (infos[i].valid_data) each(*static_cast<const T*>(samples[i]));
    dds_return_loan(reader, samples, n);
  }
}

}  // namespace

std::vector<StateRecord> Subscriber::take_states() {
  std::vector<StateRecord> out;
  take_all<impactsim_dds_JointState>(impl_->state, [&](const impactsim_dds_JointState& m) {
    StateRecord r;
    r.job_id = m.job_id;
    r.sample_index = m.sample_index;
    r.sim_time = m.sim_time;
    r.wall_time_ns = m.wall_time_ns;
    r.theta = vec_of(m.theta);
    r.theta_dot = vec_of(m.theta_dot);
    r.tau = vec_of(m.tau);
    r.x[0] = m.x[0];
    r.x[1] = m.x[1];
    r.xdot[0] = m.xdot[0];
    r.xdot[1] = m.xdot[1];
    r.h = m.h;
    r.kappa = m.kappa;
    r.progress = m.progress;
    r.terms = m.terms_added;
    out.push_back(std::move(r));
  });
  return out;
}

std::vector<StateRecord> Subscriber::take_ros_states() {
  std::vector<StateRecord> out;
  if (impl_->ros == 0) return out;
  take_all<sensor_msgs_msg_dds__JointState_>(impl_->ros, [&](const sensor_msgs_msg_dds__JointState_& m) {
    StateRecord r;
    r.job_id = m.header.frame_id;
    for (uint32_t i = 0; i < m.name._length; ++i) r.names.emplace_back(m.name._buffer[i]);
    r.wall_time_ns = static_cast<std::int64_t>(m.header.stamp.sec) * 1000000000 + m.header.stamp.nanosec;
    r.theta = vec_of(m.position);
    r.theta_dot = vec_of(m.velocity);
    r.tau = vec_of(m.effort);
    out.push_back(std::move(r));
  });
  return out;
}

std::vector<StatusRecord> Subscriber::take_statuses() {
  std::vector<StatusRecord> out;
  take_all<impactsim_dds_JobStatus>(impl_->status, [&](const impactsim_dds_JobStatus& m) {
    StatusRecord r;
    r.job_id = m.job_id;
    r.state = m.state;
    r.state_name = m.state_name;
    r.progress = m.progress;
    r.sim_time = m.sim_time;
    r.error = m.error;
    for (uint32_t i = 0; i < m.impacts._length; ++i) {
      const auto& ev = m.impacts._buffer[i];
      r.impacts.push_back({ev.time, ev.impulse, ev.h, ev.wall});
    }
    r.finished = m.finished;
    r.end_reason = m.end_reason;
    r.has_impact = m.has_impact;
    r.impact_time = m.impact_time;
    r.impulse = m.impulse;
    r.h_at_impact = m.h_at_impact;
    r.peak_abs_tau = vec_of(m.peak_abs_tau);
    r.wall_time_ns = m.wall_time_ns;
    r.states_published = m.states_published;
    for (uint32_t i = 0; i < m.term_names._length; ++i) r.term_names.emplace_back(m.term_names._buffer[i]);
    out.push_back(std::move(r));
  });
  return out;
}

}  // namespace impactsim::dds
