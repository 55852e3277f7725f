// The pieces every impactctl figure is written with (plot.cpp for a run,
// plot_batch.cpp for a batch): gnuplot strings and numbers in the classic
// locale, the colours, and the script that writes each figure once per
// format.
#pragma once

#include <sstream>
#include <string>
#include <vector>

#include "plot.hpp"

namespace impactsim::client::plot_script {

// The i-th series colour (cycling).
const char* colour(std::size_t i);

// A gnuplot script or data block being written: the classic locale, so
// that column numbers and indices never get a digit grouping.
struct ScriptStream : std::ostringstream {
  ScriptStream();
};

// Numbers as to_chars writes them (gnuplot reads '.' whatever the locale):
// data (9 digits, "NaN" for a missing value), legends (3), labels (6).
std::string num(double v);
std::string short_num(double v);
std::string label_num(double v);
// A gnuplot double-quoted string.
std::string quote(const std::string& s);
// A finite number, parsed as impactctl parses numbers.
bool parse_finite(const std::string& s, double& v);

// One figure: its file suffix ("-arm"), what it shows, its commands.
struct Body {
  std::string suffix;
  std::string what;
  std::string commands;
};
// The whole script: the data blocks, then every body once per format of
// `style` into STEM+suffix.FORMAT; `figures` receives what it will write.
std::string emit(const std::string& data, const std::vector<Body>& bodies, const std::string& stem,
                 const PlotStyle& style, std::vector<Figure>& figures, const std::string& heading);

}  // namespace impactsim::client::plot_script
