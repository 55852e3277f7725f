// Scenario and result documents: YAML or JSON text ⇄ protobuf messages, by
// the messages' own field names (reflection), with every problem reported
// by its field path.
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include <google/protobuf/message.h>

#include "impactsim/core/simulate.hpp"

namespace YAML {
class Node;
}

namespace impactsim::schema {

using Issue = core::ValidationIssue;

// Largest document accepted, bytes.
inline constexpr std::size_t kMaxDocumentBytes = 16u << 20;

// Parses YAML (JSON is YAML) into `message`. Unknown fields, wrong types and
// unknown enum names are errors; enum values are their short lower-case
// names (TERM_MODE_SWITCHED ↔ "switched"), the full name is accepted too.
// Returns every problem found; the message is filled as far as possible.
// YAML aliases may repeat an anchor's content, but the document may not
// expand to more values than its text has bytes (parse_node: than
// kMaxDocumentBytes).
std::vector<Issue> parse_document(std::string_view text, google::protobuf::Message& message);
std::vector<Issue> parse_node(const YAML::Node& node, google::protobuf::Message& message);

// Reads a file (or "-" for standard input) and parses it. A read failure is
// reported with path "" and the reason.
std::vector<Issue> load_document(const std::string& path, google::protobuf::Message& message);
// The bytes of `path` ('-': standard input; a pipe or FIFO too), at most
// kMaxDocumentBytes of them, read in pieces: false with `error` ("PATH is
// more than the limit of N bytes", "cannot read PATH: ...") otherwise.
bool read_document_text(const std::string& path, std::string& text, std::string& error);

struct JsonOptions {
  int indent = 2;                  // 0: one line
  bool null_for_unset_optional = true;
};
// JSON with proto field names and short enum names; doubles round-trip
// (%.17g); non-finite numbers become null.
std::string to_json(const google::protobuf::Message& message, const JsonOptions& options = {});
// The pieces to_json writes with, for JSON assembled by hand: a string
// literal with its quotes, and a number in its shortest round-trip form
// (null when not finite).
std::string json_string(std::string_view s);
std::string json_number(double v);

// "TERM_MODE_SWITCHED" of enum TermMode → "switched".
std::string enum_short_name(const google::protobuf::EnumValueDescriptor& value);

std::string format_issues(const std::vector<Issue>& issues);

// Sets one field of `root` by path, e.g. "simulation.dt", "initial.theta_deg[2]",
// "walls[0].normal", "controller.preset". `value` is YAML: a scalar, a list
// "[1, 2]" or a mapping "{a: 1}". An index may be the list's size (append).
// Used by --set, sweep axes and the server's sweeps alike.
std::vector<Issue> set_path(google::protobuf::Message& root, std::string_view path,
                            std::string_view value);

// "PATH=VALUE" → set_path(root, PATH, VALUE).
std::vector<Issue> apply_assignment(google::protobuf::Message& root, std::string_view assignment);

}  // namespace impactsim::schema
