#include "store_lock.hpp"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <string>

#include "support/temp_dir.hpp"

namespace impactsim::server {
namespace {

namespace fs = std::filesystem;
using impactsim::testing::TempDir;

// flock() locks belong to an open file, so a second lock from this process
// is refused as one from another server would be.
TEST(StoreLock, TheStoresLockHoldsItsPidAndRefusesASecondHolderNamingIt) {
  TempDir tmp;
  const std::string path = tmp.file("jobs.db");
  std::string error;
  const int fd = lock_store(path, path, error);
  ASSERT_GE(fd, 0) << error;
  std::string pid;
  std::ifstream(path + ".lock") >> pid;
  EXPECT_EQ(pid, std::to_string(getpid()));
  EXPECT_EQ(lock_store(path, path, error), -1);
  EXPECT_EQ(error, "the store " + path + " is in use by another impactsim-server (pid " + pid + "), which holds " +
                       path + ".lock; one store serves one server: stop that one or give this one another --store");
  // Through another name: the lock is the real file's, and both names are said.
  const std::string link = tmp.file("link.db");
  EXPECT_EQ(lock_store(link, path, error), -1);
  EXPECT_EQ(error.rfind("the store " + link + " (" + path + ") is in use by another impactsim-server", 0), 0u)
      << error;
  EXPECT_FALSE(fs::exists(link + ".lock"));
  close(fd);  // the lock goes with its descriptor
  const int again = lock_store(path, path, error);
  EXPECT_GE(again, 0) << error;
  close(again);
}

// Review: a lock file that was a symbolic link had its target truncated to
// the pid. It is refused, and the target is untouched.
TEST(StoreLock, ALockFileThatIsASymbolicLinkOrNotAFileIsRefused) {
  TempDir tmp;
  const std::string path = tmp.file("jobs.db"), victim = tmp.file("victim");
  std::ofstream(victim) << "important contents";
  fs::create_symlink(victim, path + ".lock");
  std::string error;
  EXPECT_EQ(lock_store(path, path, error), -1);
  EXPECT_EQ(error, "cannot create the store's lock file " + path + ".lock: it is a symbolic link");
  std::string kept;
  std::getline(std::ifstream(victim), kept);
  EXPECT_EQ(kept, "important contents");
  const std::string other = tmp.file("other.db");
  fs::create_directory(other + ".lock");
  EXPECT_EQ(lock_store(other, other, error), -1);
  EXPECT_NE(error.find(other + ".lock"), std::string::npos) << error;
}

TEST(StoreLock, TheDatabaseFileIsLockedUnderEveryNameItHas) {
  TempDir tmp;
  const std::string path = tmp.file("jobs.db"), hard = tmp.file("hard.db");
  std::string error;
  const int fd = lock_database_file(path, error);  // creates it
  ASSERT_GE(fd, 0) << error;
  ASSERT_EQ(link(path.c_str(), hard.c_str()), 0);
  EXPECT_EQ(lock_database_file(hard, error), -1);
  EXPECT_NE(error.find("the store " + hard + " is in use by another impactsim-server under another name"),
            std::string::npos)
      << error;
  close(fd);
  const int again = lock_database_file(hard, error);
  EXPECT_GE(again, 0) << error;
  close(again);
  EXPECT_EQ(lock_database_file(tmp.file("no/such/dir.db"), error), -1);
  EXPECT_NE(error.find("cannot open the store " + tmp.file("no/such/dir.db") + ": No such file or directory"),
            std::string::npos)
      << error;
}

}  // namespace
}  // namespace impactsim::server
