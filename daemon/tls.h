#ifndef PANOLOC_DAEMON_TLS_H_
#define PANOLOC_DAEMON_TLS_H_

// The daemon's TLS identity (docs/security.md, "Transport security"): a private key and a
// self-signed certificate in the data directory, made at the first start and kept across
// restarts. Clients pin the certificate's SHA-256 fingerprint instead of trusting a CA.

#include <boost/asio/ssl/context.hpp>
#include <memory>
#include <string>

namespace panoloc::daemon {

struct TlsIdentity {
  std::string key_path;   // DATA_DIR/tls.key (PEM, 0600)
  std::string cert_path;  // DATA_DIR/tls.crt (PEM, 0600)
  std::string key_pem;
  std::string cert_pem;
  std::string fingerprint;  // SHA-256 of the certificate (DER), 64 lower-case hex digits
};

// Reads the key and certificate from `data_dir`, creating both (an ECDSA P-256 key and a
// self-signed certificate valid for 100 years) when neither exists. Creation writes temporary
// files and renames them into place, the certificate before the key, so that a crash leaves no
// half-written file; a certificate without its key is such a leftover and is replaced. A key
// file that cannot be parsed, a key without its certificate, or a certificate that does not
// belong to the key is an error naming the file, never replaced. On failure returns false and
// sets `*error`.
bool LoadOrCreateTlsIdentity(const std::string& data_dir, TlsIdentity* out, std::string* error);

// A TLS 1.3 server context holding `identity`. Null and `*error` set on failure.
std::unique_ptr<boost::asio::ssl::context> MakeTlsServerContext(const TlsIdentity& identity,
                                                                std::string* error);

}  // namespace panoloc::daemon

#endif  // PANOLOC_DAEMON_TLS_H_
