#ifndef PANOLOC_CLIENT_FINGERPRINT_H_
#define PANOLOC_CLIENT_FINGERPRINT_H_

// Certificate fingerprints as panoloc pins them: SHA-256 of the certificate's DER bytes, written
// as 64 lower-case hex digits (`panolocd token` prints it).

#include <string>

namespace panoloc::client {

// The fingerprint of a DER-encoded certificate.
std::string FingerprintOfDer(const unsigned char* der, size_t size);

// The fingerprint of the first certificate in PEM text; empty and `*error` set when there is
// none.
std::string FingerprintOfPem(const std::string& pem, std::string* error);

// A fingerprint as a user may write it: 64 hex digits in either case, optionally separated by
// colons and prefixed by "sha256:" or "SHA256 Fingerprint=" (as `openssl x509 -fingerprint
// -sha256` prints it). Returns the 64 lower-case digits, or empty when `text` is not one.
std::string NormalizeFingerprint(const std::string& text);

}  // namespace panoloc::client

#endif  // PANOLOC_CLIENT_FINGERPRINT_H_
