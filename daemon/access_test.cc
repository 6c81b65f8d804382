// The access checks the TCP API and the web gateway share (daemon/access.h): which peers are on
// loopback, the constant-time token comparison, and what a presented token allows.

#include "daemon/access.h"

#include <gtest/gtest.h>

#include <string>

namespace panoloc::daemon {
namespace {

const std::string kToken(64, 'a');
const std::string kWatch(64, 'b');

TEST(AccessTest, LoopbackPeersAreTheLoopbackAddressesOnly) {
  for (const char* a : {"127.0.0.1", "127.1.2.3", "::1", "::ffff:127.0.0.1", "::ffff:127.9.9.9"}) {
    EXPECT_TRUE(IsLoopbackPeer(std::string(a))) << a;
    EXPECT_TRUE(IsLoopbackPeer(boost::asio::ip::make_address(a))) << a;
  }
  for (const char* a :
       {"0.0.0.0", "192.168.1.5", "128.0.0.1", "::", "::2", "::ffff:10.0.0.1", "fe80::1"}) {
    EXPECT_FALSE(IsLoopbackPeer(std::string(a))) << a;
    EXPECT_FALSE(IsLoopbackPeer(boost::asio::ip::make_address(a))) << a;
  }
}

TEST(AccessTest, NamesAndGarbageAreNotLoopbackPeers) {
  // A peer address is numeric; a name is never resolved (it could resolve to anything later).
  for (const char* a : {"localhost", "", "127.0.0.1:7878", "127.0.0.1 ", "[::1]", "127.0.0.256"}) {
    EXPECT_FALSE(IsLoopbackPeer(std::string(a))) << '"' << a << '"';
  }
}

TEST(AccessTest, TokenEqualsComparesWholeStrings) {
  EXPECT_TRUE(TokenEquals(kToken, kToken));
  EXPECT_TRUE(TokenEquals("", ""));
  EXPECT_FALSE(TokenEquals(kToken, kWatch));
  EXPECT_FALSE(TokenEquals(kToken, kToken.substr(0, 63)));
  EXPECT_FALSE(TokenEquals(kToken + "a", kToken));
  std::string last = kToken;
  last.back() = 'c';
  EXPECT_FALSE(TokenEquals(kToken, last));
  std::string first = kToken;
  first.front() = 'c';
  EXPECT_FALSE(TokenEquals(kToken, first));
  // Bytes that differ only in the high bit, and embedded NULs.
  EXPECT_FALSE(TokenEquals(std::string("a\x80", 2), std::string("a\x00", 2)));
  EXPECT_TRUE(TokenEquals(std::string("a\0b", 3), std::string("a\0b", 3)));
}

TEST(AccessTest, CheckTokenGivesFullAccessForTheTokenAndReadOnlyForTheWatchToken) {
  for (bool required : {false, true}) {
    EXPECT_EQ(CheckToken(kToken, kToken, kWatch, required), TokenCheck::kFull);
    EXPECT_EQ(CheckToken(kWatch, kToken, kWatch, required), TokenCheck::kReadOnly);
    EXPECT_EQ(CheckToken(kToken + "x", kToken, kWatch, required), TokenCheck::kWrongToken);
    EXPECT_EQ(CheckToken("x", kToken, kWatch, required), TokenCheck::kWrongToken);
  }
}

TEST(AccessTest, CheckTokenWithoutATokenDependsOnWhetherOneIsRequired) {
  EXPECT_EQ(CheckToken("", kToken, kWatch, /*token_required=*/false), TokenCheck::kFull);
  EXPECT_EQ(CheckToken("", kToken, kWatch, /*token_required=*/true), TokenCheck::kMissingToken);
}

TEST(AccessTest, AnEmptyConfiguredTokenMatchesNothing) {
  // A daemon without a watch token must not take any token for it, nor an empty one.
  EXPECT_EQ(CheckToken(kWatch, kToken, "", false), TokenCheck::kWrongToken);
  EXPECT_EQ(CheckToken(kToken, "", kWatch, false), TokenCheck::kWrongToken);
  EXPECT_EQ(CheckToken(kWatch, "", kWatch, true), TokenCheck::kReadOnly);
  EXPECT_EQ(CheckToken("", "", "", true), TokenCheck::kMissingToken);
}

TEST(AccessTest, CheckAccessRefusesOnlyMutatingRequestsToReadOnlySessions) {
  proto::Request forget;
  forget.mutable_forget_spot()->set_name("kitchen");
  proto::Request status;
  status.mutable_get_status();
  EXPECT_EQ(CheckAccess(Access::kFull, forget), "");
  EXPECT_EQ(CheckAccess(Access::kReadOnly, status), "");
  const std::string why = CheckAccess(Access::kReadOnly, forget);
  EXPECT_NE(why.find("forget_spot"), std::string::npos) << why;
  EXPECT_NE(why.find("watch token"), std::string::npos) << why;
}

}  // namespace
}  // namespace panoloc::daemon
