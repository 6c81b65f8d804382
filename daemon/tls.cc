#include "daemon/tls.h"

#include <fcntl.h>
#include <openssl/bio.h>
#include <openssl/bn.h>
#include <openssl/err.h>
#include <openssl/evp.h>
#include <openssl/pem.h>
#include <openssl/rand.h>
#include <openssl/ssl.h>
#include <openssl/x509.h>
#include <openssl/x509v3.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <fstream>
#include <sstream>

#include "client/fingerprint.h"
#include "daemon/token.h"

namespace panoloc::daemon {

namespace {

template <typename T, void (*Free)(T*)>
struct Deleter {
  void operator()(T* p) const { Free(p); }
};
using BioPtr = std::unique_ptr<BIO, Deleter<BIO, BIO_free_all>>;
using KeyPtr = std::unique_ptr<EVP_PKEY, Deleter<EVP_PKEY, EVP_PKEY_free>>;
using CertPtr = std::unique_ptr<X509, Deleter<X509, X509_free>>;

// The most files this code reads: a PEM key or certificate is a few hundred bytes.
constexpr size_t kMaxPemBytes = 64 * 1024;

std::string OpenSslError() {
  const unsigned long e = ERR_get_error();
  ERR_clear_error();
  if (e == 0) return "unknown OpenSSL error";
  char buf[256];
  ERR_error_string_n(e, buf, sizeof(buf));
  return buf;
}

// 0: read; 1: does not exist; -1: error (in *error).
int ReadSmallFile(const std::string& path, std::string* out, std::string* error) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC | O_NOFOLLOW);
  if (fd < 0) {
    if (errno == ENOENT) return 1;
    *error = "cannot read '" + path + "': " + std::strerror(errno);
    return -1;
  }
  out->clear();
  char buf[4096];
  while (true) {
    const ssize_t n = ::read(fd, buf, sizeof(buf));
    if (n < 0) {
      *error = "cannot read '" + path + "': " + std::strerror(errno);
      ::close(fd);
      return -1;
    }
    if (n == 0) break;
    out->append(buf, static_cast<size_t>(n));
    if (out->size() > kMaxPemBytes) {
      *error = "'" + path + "' is larger than " + std::to_string(kMaxPemBytes) +
               " bytes: not a TLS key or certificate";
      ::close(fd);
      return -1;
    }
  }
  ::close(fd);
  return 0;
}

std::string BioText(BIO* bio) {
  char* data = nullptr;
  const long n = BIO_get_mem_data(bio, &data);
  return n > 0 ? std::string(data, static_cast<size_t>(n)) : std::string();
}

// Writes `text` to `path` through a temporary file, fsync and rename (owner-only).
std::string WriteAtomically(const std::string& path, const std::string& text) {
  const std::string tmp = path + ".tmp";
  ::unlink(tmp.c_str());
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0600);
  if (fd < 0) return "cannot create '" + tmp + "': " + std::strerror(errno);
  const bool ok = ::write(fd, text.data(), text.size()) == static_cast<ssize_t>(text.size()) &&
                  ::fsync(fd) == 0;
  const int err = errno;
  ::close(fd);
  if (!ok || ::rename(tmp.c_str(), path.c_str()) != 0) {
    const int e = ok ? errno : err;
    ::unlink(tmp.c_str());
    return "cannot write '" + path + "': " + std::strerror(e);
  }
  return {};
}

// A new ECDSA P-256 key and a self-signed certificate for it, as PEM.
std::string Generate(std::string* key_pem, std::string* cert_pem) {
  KeyPtr key(EVP_PKEY_Q_keygen(nullptr, nullptr, "EC", "P-256"));
  if (!key) return "cannot generate a TLS key: " + OpenSslError();
  CertPtr cert(X509_new());
  if (!cert) return "cannot make a certificate: " + OpenSslError();
  unsigned char serial[16];
  if (RAND_bytes(serial, sizeof(serial)) != 1) return "no random bytes: " + OpenSslError();
  serial[0] &= 0x7f;  // a positive serial number
  std::unique_ptr<BIGNUM, Deleter<BIGNUM, BN_free>> bn(BN_bin2bn(serial, sizeof(serial), nullptr));
  bool ok = bn && X509_set_version(cert.get(), 2) == 1 &&
            BN_to_ASN1_INTEGER(bn.get(), X509_get_serialNumber(cert.get())) != nullptr &&
            X509_gmtime_adj(X509_getm_notBefore(cert.get()), -24 * 3600) != nullptr &&
            X509_time_adj_ex(X509_getm_notAfter(cert.get()), 36525, 0, nullptr) != nullptr &&
            X509_set_pubkey(cert.get(), key.get()) == 1;
  X509_NAME* name = X509_get_subject_name(cert.get());
  ok = ok &&
       X509_NAME_add_entry_by_txt(name, "CN", MBSTRING_ASC,
                                  reinterpret_cast<const unsigned char*>("panolocd"), -1, -1,
                                  0) == 1 &&
       X509_set_issuer_name(cert.get(), name) == 1 &&
       X509_sign(cert.get(), key.get(), EVP_sha256()) > 0;
  if (!ok) return "cannot make a self-signed certificate: " + OpenSslError();
  BioPtr kb(BIO_new(BIO_s_mem()));
  BioPtr cb(BIO_new(BIO_s_mem()));
  if (!kb || !cb ||
      PEM_write_bio_PrivateKey(kb.get(), key.get(), nullptr, nullptr, 0, nullptr, nullptr) != 1 ||
      PEM_write_bio_X509(cb.get(), cert.get()) != 1) {
    return "cannot encode the TLS key: " + OpenSslError();
  }
  *key_pem = BioText(kb.get());
  *cert_pem = BioText(cb.get());
  return {};
}

// Checks that the PEM texts are a key and a certificate of that key.
std::string CheckPair(const TlsIdentity& id) {
  BioPtr kb(BIO_new_mem_buf(id.key_pem.data(), static_cast<int>(id.key_pem.size())));
  KeyPtr key(kb ? PEM_read_bio_PrivateKey(kb.get(), nullptr, nullptr, nullptr) : nullptr);
  if (!key) {
    ERR_clear_error();
    return "TLS key file '" + id.key_path +
           "' is damaged (not a PEM private key); restore it from a backup, or move it and '" +
           id.cert_path +
           "' away to create a new key and certificate (every client must then pin the new "
           "fingerprint)";
  }
  BioPtr cb(BIO_new_mem_buf(id.cert_pem.data(), static_cast<int>(id.cert_pem.size())));
  CertPtr cert(cb ? PEM_read_bio_X509(cb.get(), nullptr, nullptr, nullptr) : nullptr);
  if (!cert) {
    ERR_clear_error();
    return "TLS certificate file '" + id.cert_path +
           "' is damaged (not a PEM certificate); restore it from a backup, or move it and '" +
           id.key_path + "' away to create a new key and certificate";
  }
  if (X509_check_private_key(cert.get(), key.get()) != 1) {
    ERR_clear_error();
    return "TLS certificate '" + id.cert_path + "' does not belong to the key '" + id.key_path +
           "'; restore the pair from a backup, or move both away to create a new one";
  }
  return {};
}

// An exclusive flock on the data directory itself while the identity is read or made, so that
// `panolocd token` and a starting daemon do not create two.
class DirLock {
 public:
  explicit DirLock(const std::string& dir)
      : fd_(::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC)) {
    if (fd_ >= 0) ::flock(fd_, LOCK_EX);
  }
  ~DirLock() {
    if (fd_ >= 0) ::close(fd_);
  }
  DirLock(const DirLock&) = delete;
  DirLock& operator=(const DirLock&) = delete;

 private:
  int fd_;
};

}  // namespace

bool LoadOrCreateTlsIdentity(const std::string& data_dir, TlsIdentity* out, std::string* error) {
  if (std::string err = EnsureDataDir(data_dir); !err.empty()) {
    *error = err;
    return false;
  }
  DirLock lock(data_dir);
  TlsIdentity id;
  id.key_path = data_dir + "/tls.key";
  id.cert_path = data_dir + "/tls.crt";
  const int key_state = ReadSmallFile(id.key_path, &id.key_pem, error);
  if (key_state < 0) return false;
  const int cert_state = ReadSmallFile(id.cert_path, &id.cert_pem, error);
  if (cert_state < 0) return false;
  if (key_state == 0 && cert_state == 1) {
    *error = "TLS key '" + id.key_path + "' has no certificate ('" + id.cert_path +
             "' is missing); restore it from a backup, or move the key away to create a new "
             "key and certificate";
    return false;
  }
  if (key_state == 1) {
    // No key: a first start (or a certificate left by a creation that was interrupted).
    if (std::string err = Generate(&id.key_pem, &id.cert_pem); !err.empty()) {
      *error = err;
      return false;
    }
    if (std::string err = WriteAtomically(id.cert_path, id.cert_pem); !err.empty()) {
      *error = err;
      return false;
    }
    if (std::string err = WriteAtomically(id.key_path, id.key_pem); !err.empty()) {
      *error = err;
      return false;
    }
  }
  if (std::string err = CheckPair(id); !err.empty()) {
    *error = err;
    return false;
  }
  std::string why;
  id.fingerprint = client::FingerprintOfPem(id.cert_pem, &why);
  if (id.fingerprint.empty()) {
    *error = "TLS certificate '" + id.cert_path + "': " + why;
    return false;
  }
  *out = std::move(id);
  return true;
}

std::unique_ptr<boost::asio::ssl::context> MakeTlsServerContext(const TlsIdentity& identity,
                                                                std::string* error) {
  auto ctx = std::make_unique<boost::asio::ssl::context>(boost::asio::ssl::context::tls_server);
  SSL_CTX* native = ctx->native_handle();
  boost::system::error_code ec;
  if (SSL_CTX_set_min_proto_version(native, TLS1_3_VERSION) != 1) {
    *error = "cannot require TLS 1.3: " + OpenSslError();
    return nullptr;
  }
  ctx->set_options(boost::asio::ssl::context::no_compression, ec);
  ctx->use_certificate_chain(boost::asio::buffer(identity.cert_pem), ec);
  if (!ec) {
    ctx->use_private_key(boost::asio::buffer(identity.key_pem), boost::asio::ssl::context::pem, ec);
  }
  if (ec) {
    *error = "cannot load the TLS key and certificate: " + ec.message();
    return nullptr;
  }
  return ctx;
}

}  // namespace panoloc::daemon
