// The time now as a protobuf Timestamp, to the nanosecond of the system
// clock. (protobuf 3.21's TimeUtil::GetCurrentTime() has whole seconds only
// here: a job's submitted_at, started_at and finished_at were truncated to
// the second, so its queue wait and run time could not be read from them.)
#pragma once

#include <google/protobuf/timestamp.pb.h>

#include <chrono>
#include <cstdint>

namespace impactsim::server {

inline google::protobuf::Timestamp now_timestamp() {
  const std::int64_t ns =
      std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::system_clock::now().time_since_epoch()).count();
  google::protobuf::Timestamp t;
  t.set_seconds(ns / 1000000000);
  t.set_nanos(static_cast<std::int32_t>(ns % 1000000000));
  return t;
}

}  // namespace impactsim::server
