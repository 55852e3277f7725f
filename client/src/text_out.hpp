// Small output helpers shared by the commands: a JSON array of numbers for
// the hand-assembled --json outputs, and terminal colour that honours
// NO_COLOR (https://no-color.org) and is only ever used on a terminal.
#pragma once

#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <string>
#include <string_view>
#include <vector>

#include "impactsim/schema/document.hpp"

namespace impactsim::client {

// JSON pieces as to_json writes them (schema/src/document.cpp).
using schema::json_number;
using schema::json_string;

// `text` ending its last line: a message as a server gives it has no
// newline at its end, one that lists issues has.
inline std::string ended_line(const std::string& text) {
  return text.empty() || text.back() == '\n' ? text : text + "\n";
}

inline std::string json_numbers(const std::vector<double>& v) {
  std::string s = "[";
  for (std::size_t i = 0; i < v.size(); ++i) s += (i ? ", " : "") + json_number(v[i]);
  return s + "]";
}

// Colour on `fd` only if it is a terminal, NO_COLOR is unset or empty and
// TERM is not "dumb".
inline bool colour_enabled(int fd) {
  const char* no_colour = std::getenv("NO_COLOR");
  if (no_colour != nullptr && no_colour[0] != '\0') return false;
  const char* term = std::getenv("TERM");
  if (term != nullptr && std::string_view(term) == "dumb") return false;
  return ::isatty(fd) == 1;
}

enum class Colour { red, green, yellow };

inline std::string paint(const std::string& text, Colour c, bool enabled) {
  if (!enabled) return text;
  const char* code = c == Colour::red ? "\033[31m" : c == Colour::green ? "\033[32m" : "\033[33m";
  return code + text + "\033[0m";
}

}  // namespace impactsim::client
