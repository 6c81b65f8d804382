// Space can always be freed: on a full file system (a small tmpfs made for the test) a learn
// fails cleanly, and forgetting a spot still works thanks to the store's reserve file. Skipped,
// saying why, where a tmpfs cannot be mounted (it needs root or CAP_SYS_ADMIN).

#include <fcntl.h>
#include <gtest/gtest.h>
#include <sys/mount.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <string>

#include "storage/model_store.h"
#include "storage/testing/test_records.h"

namespace panoloc {
namespace {

namespace fs = std::filesystem;

class DiskFullTest : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string tmpl = (fs::temp_directory_path() / "panoloc-diskfull-XXXXXX").string();
    ASSERT_NE(::mkdtemp(tmpl.data()), nullptr);
    dir_ = tmpl;
    if (::mount("tmpfs", dir_.c_str(), "tmpfs", MS_NOSUID | MS_NODEV, "size=4m,mode=0700") != 0) {
      GTEST_SKIP() << "cannot mount a 4 MiB tmpfs on " << dir_ << " (" << std::strerror(errno)
                   << "): the full-disk test needs root or CAP_SYS_ADMIN";
    }
    mounted_ = true;
  }
  void TearDown() override {
    if (mounted_) ::umount2(dir_.c_str(), MNT_DETACH);
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }
  // Writes a file until the file system is full.
  void FillDisk() {
    const int fd = ::open((dir_ + "/filler").c_str(), O_WRONLY | O_CREAT | O_APPEND, 0600);
    ASSERT_GE(fd, 0);
    const std::string block(4096, 'f');
    for (int i = 0; i < 4096; ++i) {
      if (::write(fd, block.data(), block.size()) != static_cast<ssize_t>(block.size())) break;
    }
    ::close(fd);
  }
  std::string dir_;
  bool mounted_ = false;
};

TEST_F(DiskFullTest, ForgetWorksOnAFullDiskAndALearnFailsCleanly) {
  storage::ModelStore::Options options;
  options.reserve_bytes = 512 * 1024;
  auto store = storage::ModelStore::Open(dir_ + "/models.db", options);
  ASSERT_TRUE(store.ok()) << store.status().ToString();
  ASSERT_TRUE(fs::exists(dir_ + "/models.db.reserve"));
  for (int i = 0; i < 5; ++i) {
    std::string name = "s";
    name += std::to_string(i);  // (not "s" + ...: GCC 12 warns falsely about that)
    ASSERT_TRUE((*store)->PutSpot(storage::testing::RandomSpot(name, i)).ok());
  }
  FillDisk();
  // A learn on the full disk stores nothing and says why.
  const storage::Status put = (*store)->PutSpot(storage::testing::RandomSpot("new", 99));
  EXPECT_FALSE(put.ok());
  std::cout << "[ measure  ] PutSpot on the full disk: " << put.ToString() << "\n";
  // Forgetting frees space all the same.
  const storage::Status forget = (*store)->ForgetSpot("s0");
  EXPECT_TRUE(forget.ok()) << forget.ToString();
  auto listing = (*store)->ListSpots();
  ASSERT_TRUE(listing.ok());
  EXPECT_EQ(listing->spots.size(), 4u);
  for (const auto& s : listing->spots) EXPECT_NE(s.name, "new");
  EXPECT_TRUE((*store)->ForgetSpot("s1").ok());
  // Reopened, every change is there.
  store->reset();
  fs::remove(dir_ + "/filler");
  auto again = storage::ModelStore::Open(dir_ + "/models.db", options);
  ASSERT_TRUE(again.ok()) << again.status().ToString();
  auto after = (*again)->ListSpots();
  ASSERT_TRUE(after.ok());
  EXPECT_EQ(after->spots.size(), 3u);
  EXPECT_TRUE(fs::exists(dir_ + "/models.db.reserve"));  // made again once there was room
}

}  // namespace
}  // namespace panoloc
