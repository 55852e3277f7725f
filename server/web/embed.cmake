# Writes OUT, a C++ file that defines the web view's page and script from
# server/web/ (run at build time, so an edit of either file rebuilds it).
file(READ "${SRC}/index.html" html)
file(READ "${SRC}/app.js" js)
foreach(text html js)
  string(FIND "${${text}}" ")IMPACTSIM_WEB\"" clash)
  if(NOT clash EQUAL -1)
    message(FATAL_ERROR "server/web: the text contains the raw-string delimiter )IMPACTSIM_WEB\"")
  endif()
endforeach()
file(WRITE "${OUT}.tmp" "// Generated from server/web/ by embed.cmake; do not edit.
#include <string>

namespace impactsim::server {

const std::string& web_index_html() {
  static const std::string text = R\"IMPACTSIM_WEB(${html})IMPACTSIM_WEB\";
  return text;
}

const std::string& web_app_js() {
  static const std::string text = R\"IMPACTSIM_WEB(${js})IMPACTSIM_WEB\";
  return text;
}

}  // namespace impactsim::server
")
file(COPY_FILE "${OUT}.tmp" "${OUT}" ONLY_IF_DIFFERENT)
