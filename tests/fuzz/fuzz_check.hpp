// Invariant checks for the fuzz targets: a violated one aborts with a
// message, which libFuzzer (and the replay driver) report as a crash.
#pragma once

#include <google/protobuf/stubs/logging.h>

#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "impactsim/core/simulate.hpp"

namespace impactsim::fuzz {

[[noreturn]] inline void violated(const std::string& what) {
  std::fprintf(stderr, "fuzz invariant violated: %s\n", what.c_str());
  std::abort();
}

// Protobuf logs every message it refuses to parse (invalid UTF-8, say): noise
// at thousands of inputs a second. The targets check outcomes instead.
inline const bool kProtobufQuiet = (google::protobuf::SetLogHandler(nullptr), true);

inline void expect(bool ok, const std::string& what) {
  if (!ok) violated(what);
}

// Every rejection names the rule (the path may be empty only for a
// document-level problem such as a YAML syntax error).
inline void expect_explained(const std::vector<core::ValidationIssue>& issues, const char* where) {
  for (const auto& i : issues)
    expect(!i.message.empty(), std::string(where) + ": an issue at '" + i.path + "' without a message");
}

}  // namespace impactsim::fuzz
