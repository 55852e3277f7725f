// Where impactctl's server commands connect, and the checks of the TLS
// flags before anything connects. No gRPC here (main.cpp includes it).
#pragma once

#include <string>

namespace impactsim::client {

// The longest deadline or timeout any option or suite field takes, s (~31
// years): past it the clocks' nanoseconds overflow.
inline constexpr double kMaxSeconds = 1e9;

struct Connection {
  std::string server = "127.0.0.1:50051";  // --server / IMPACTSIM_SERVER
  std::string token;                       // --token / IMPACTSIM_TOKEN
  std::string tls_ca;                      // --tls-ca: verify the server with this CA (enables TLS)
  std::string tls_cert, tls_key;           // --tls-cert/--tls-key: client certificate (mTLS)
  double timeout = 30.0;                   // per call, s (0: none)
  int retries = 5;                         // on UNAVAILABLE, with exponential backoff
};

// The TLS flags checked before anything connects: --tls-cert and --tls-key
// go together and need --tls-ca (which turns TLS on); each file must be
// readable and hold a PEM block of its kind (CERTIFICATE, PRIVATE KEY).
// Otherwise false, with a message that names the flag and the file: a usage
// error (kExitInvalidInput), never a plaintext channel or the default trust
// roots.
bool check_tls(const Connection& c, std::string& error);

}  // namespace impactsim::client
