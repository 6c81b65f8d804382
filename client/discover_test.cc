// The parts of discovery that need no Avahi daemon: the TXT record panolocd announces and
// `panoloc discover` reads, and the list as JSON and as a table.

#include "client/discover.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace panoloc::client {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;
using ::testing::IsEmpty;
using ::testing::SizeIs;

ServiceTxt Sample() {
  ServiceTxt t;
  t.name = "kitchen robot";
  t.api_major = 1;
  t.api_minor = 4;
  t.web_port = 8080;
  t.instance_id = "0123456789abcdef";
  return t;
}

TEST(DiscoverTxt, BuildsOneKeyValueStringPerField) {
  EXPECT_THAT(BuildTxt(Sample()),
              ElementsAre("name=kitchen robot", "api=1.4", "web=8080", "id=0123456789abcdef"));
}

TEST(DiscoverTxt, LeavesOutTheWebPortWhenThereIsNoPage) {
  ServiceTxt t = Sample();
  t.web_port = 0;
  EXPECT_THAT(BuildTxt(t), ElementsAre("name=kitchen robot", "api=1.4", "id=0123456789abcdef"));
}

TEST(DiscoverTxt, RoundTrips) {
  std::vector<std::string> problems;
  const ServiceTxt back = ParseTxt(BuildTxt(Sample()), &problems);
  EXPECT_THAT(problems, IsEmpty());
  EXPECT_EQ(back.name, "kitchen robot");
  EXPECT_EQ(back.api_major, 1u);
  EXPECT_EQ(back.api_minor, 4u);
  EXPECT_EQ(back.web_port, 8080);
  EXPECT_EQ(back.instance_id, "0123456789abcdef");
}

TEST(DiscoverTxt, CutsALongNameToOneTxtStringAtACharacterBoundary) {
  ServiceTxt t = Sample();
  t.name.clear();
  for (int i = 0; i < 200; ++i) t.name += "\xC3\xA9";  // "é", two bytes each
  const auto txt = BuildTxt(t);
  ASSERT_FALSE(txt.empty());
  EXPECT_LE(txt[0].size(), 255u);
  const std::string name = ParseTxt(txt).name;
  EXPECT_EQ(name.size() % 2, 0u) << "cut inside a character";
  EXPECT_EQ(name, t.name.substr(0, name.size()));
}

TEST(DiscoverTxt, IgnoresMalformedStringsAndNamesThem) {
  std::vector<std::string> problems;
  const ServiceTxt t = ParseTxt(
      {"name=r", "api=one.four", "web=70000", "web=0", "flag", "colour=red", "id=x"}, &problems);
  EXPECT_EQ(t.name, "r");
  EXPECT_EQ(t.api_major, 0u);
  EXPECT_EQ(t.web_port, 0);
  EXPECT_EQ(t.instance_id, "x");
  ASSERT_THAT(problems, SizeIs(5));
  EXPECT_THAT(problems[0], HasSubstr("api=one.four"));
  EXPECT_THAT(problems[1], HasSubstr("web=70000"));
  EXPECT_THAT(problems[3], HasSubstr("'flag'"));
  EXPECT_THAT(problems[4], HasSubstr("unknown key"));
}

TEST(DiscoverTxt, AcceptsAnEmptyValueAndAnEqualsSignInTheName) {
  const ServiceTxt t = ParseTxt({"name=a=b", "id="});
  EXPECT_EQ(t.name, "a=b");
  EXPECT_EQ(t.instance_id, "");
}

FoundRobot Robot(const std::string& name, const std::string& address, bool ipv6) {
  FoundRobot r;
  r.name = name;
  r.service_name = name;
  r.host = "robot.local";
  r.address = address;
  r.port = 7878;
  r.interface = "lo";
  r.ipv6 = ipv6;
  r.local = true;
  r.txt = Sample();
  r.txt.name = name;
  return r;
}

TEST(DiscoverList, EmptyIsAnEmptyJsonArray) {
  EXPECT_EQ(RobotsToJson({}).dump(), "[]");
  EXPECT_THAT(FormatRobots({}, 3.0), HasSubstr("no panolocd found"));
}

TEST(DiscoverList, JsonHasEveryFieldWithNumbersAsNumbers) {
  const nlohmann::json j = RobotsToJson({Robot("kitchen", "127.0.0.1", false)});
  ASSERT_TRUE(j.is_array());
  ASSERT_EQ(j.size(), 1u);
  const nlohmann::json& r = j[0];
  EXPECT_EQ(r["name"], "kitchen");
  EXPECT_EQ(r["host"], "robot.local");
  EXPECT_EQ(r["address"], "127.0.0.1");
  EXPECT_TRUE(r["port"].is_number_unsigned());
  EXPECT_EQ(r["port"], 7878);
  EXPECT_EQ(r["connect"], "127.0.0.1:7878");
  EXPECT_EQ(r["protocol"], "IPv4");
  EXPECT_EQ(r["local"], true);
  EXPECT_EQ(r["api_major"], 1);
  EXPECT_EQ(r["api_minor"], 4);
  EXPECT_EQ(r["web_port"], 8080);
  EXPECT_EQ(r["web_url"], "http://127.0.0.1:8080/");
  EXPECT_EQ(r["daemon_instance_id"], "0123456789abcdef");
}

TEST(DiscoverList, Ipv6AddressesAreBracketedForConnect) {
  EXPECT_EQ(ConnectString(Robot("r", "fe80::1%eth0", true)), "[fe80::1%eth0]:7878");
}

TEST(DiscoverList, SortsByNameAndDropsDuplicates) {
  std::vector<FoundRobot> robots = {Robot("b", "127.0.0.1", false), Robot("a", "::1", true),
                                    Robot("b", "127.0.0.1", false), Robot("a", "127.0.0.1", false)};
  SortAndDeduplicate(&robots);
  ASSERT_THAT(robots, SizeIs(3));
  EXPECT_EQ(robots[0].name, "a");
  EXPECT_FALSE(robots[0].ipv6);  // IPv4 first
  EXPECT_EQ(robots[1].name, "a");
  EXPECT_EQ(robots[2].name, "b");
}

TEST(DiscoverList, TableShowsWhereToConnectAndThePage) {
  const std::string table = FormatRobots({Robot("kitchen", "127.0.0.1", false)}, 3.0);
  EXPECT_THAT(table, HasSubstr("NAME"));
  EXPECT_THAT(table, HasSubstr("kitchen"));
  EXPECT_THAT(table, HasSubstr("127.0.0.1:7878"));
  EXPECT_THAT(table, HasSubstr("1.4"));
  EXPECT_THAT(table, HasSubstr("http://127.0.0.1:8080/"));
}

TEST(DiscoverList, ThePageBeyondLoopbackIsHttps) {
  EXPECT_EQ(WebUrl(Robot("kitchen", "192.168.1.20", false)), "https://robot.local:8080/");
  EXPECT_EQ(WebUrl(Robot("kitchen", "::1", true)), "http://[::1]:8080/");
}

}  // namespace
}  // namespace panoloc::client
