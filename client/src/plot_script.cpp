#include "plot_script.hpp"

#include <cmath>
#include <locale>

#include "impactsim/schema/numbers.hpp"

namespace impactsim::client::plot_script {

using schema::format_general;

namespace {

const char* const kColours[] = {"#1f77b4", "#d62728", "#2ca02c", "#9467bd",
                                "#ff7f0e", "#8c564b", "#e377c2", "#17becf"};

// Emitted after every `reset` (which forgets them).
const char* const kCommon =
    "set encoding utf8\n"
    "set datafile missing \"NaN\"\n"
    "set grid lc rgb \"#dddddd\"\n"
    "set key outside right top\n"
    "set clip two\n";

std::string terminal(const std::string& format) {
  if (format == "png")
    return "set terminal pngcairo size 1000,680 noenhanced font \"sans,11\" background rgb \"white\"\n";
  return "set terminal svg size 1000,680 dynamic noenhanced font \"sans,12\" background rgb \"white\"\n";
}

}  // namespace

const char* colour(std::size_t i) { return kColours[i % (sizeof kColours / sizeof *kColours)]; }

ScriptStream::ScriptStream() { imbue(std::locale::classic()); }

// The numbers of the gnuplot script and its data blocks, as to_chars
// writes them: gnuplot reads '.' whatever the locale.
std::string num(double v) {
  if (!std::isfinite(v)) return "NaN";
  return format_general(v, 9);
}

std::string short_num(double v) { return format_general(v, 3); }  // legends: "every 0.074 s"
std::string label_num(double v) { return format_general(v, 6); }  // limits: "1732.05 N·m"

// A gnuplot double-quoted string.
std::string quote(const std::string& s) {
  std::string q = "\"";
  for (char c : s) {
    if (c == '"' || c == '\\') q += '\\';
    q += c == '\n' ? ' ' : c;
  }
  return q + "\"";
}

std::string emit(const std::string& data, const std::vector<Body>& bodies, const std::string& stem,
                 const PlotStyle& style, std::vector<Figure>& figures, const std::string& heading) {
  ScriptStream s;
  s << "# " << heading << "\n# Written by impactctl plot; run `gnuplot THIS_FILE` to redraw.\n"
    << data;
  for (const std::string& format : style.formats) {
    s << terminal(format);
    for (const Body& b : bodies) {
      const std::string path = stem + b.suffix + "." + format;
      figures.push_back({path, b.what});
      s << "reset\n" << kCommon << "set output " << quote(path) << "\n" << b.commands << "unset output\n";
    }
  }
  return s.str();
}


bool parse_finite(const std::string& s, double& v) {
  double parsed = 0;
  if (!schema::parse_number(s, parsed) || !std::isfinite(parsed)) return false;
  v = parsed;
  return true;
}


}  // namespace impactsim::client::plot_script
