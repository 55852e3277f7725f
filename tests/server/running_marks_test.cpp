// The running-jobs marks beside a SQLite store (running_marks.cpp): what a
// server that died left marked is read by the next, and only that.
#include "running_marks.hpp"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <set>
#include <string>

#include "support/temp_dir.hpp"

namespace impactsim::server {
namespace {

using impactsim::testing::TempDir;

TEST(RunningMarks, WhatADeadServerLeftMarkedIsReadByTheNextAndOnlyThat) {
  TempDir tmp;
  const std::string path = tmp.file("jobs.db.running");
  std::string error;
  {
    RunningMarks dying;
    ASSERT_TRUE(dying.open(path, error)) << error;
    EXPECT_TRUE(dying.left_running().empty());
    dying.mark(0, "abc123-00000001");
    dying.mark(2, "abc123-00000003");
    dying.mark(1, "abc123-00000002");
    dying.clear(1);                    // that one ended
    dying.mark(3, std::string(64, 'x'));  // too long for a slot: not marked
  }  // the server dies: nothing else is written
  RunningMarks next;
  ASSERT_TRUE(next.open(path, error)) << error;
  EXPECT_EQ(next.left_running(), (std::set<std::string>{"abc123-00000001", "abc123-00000003"}));
  next.reset();
  EXPECT_TRUE(next.left_running().empty());
  EXPECT_EQ(std::filesystem::file_size(path), 0u);
  RunningMarks after;
  ASSERT_TRUE(after.open(path, error)) << error;
  EXPECT_TRUE(after.left_running().empty()) << "a reset forgets what was left";
}

TEST(RunningMarks, NoPathMarksNothing) {
  RunningMarks none;
  std::string error;
  ASSERT_TRUE(none.open("", error));
  none.mark(0, "abc123-00000001");
  EXPECT_TRUE(none.left_running().empty());
}

// A damaged file's slots (bytes that are no job id) are no marks; a partial
// last slot is ignored.
TEST(RunningMarks, ADamagedFileGivesNoMarks) {
  TempDir tmp;
  const std::string path = tmp.file("jobs.db.running");
  {
    std::ofstream out(path, std::ios::binary);
    std::string slot(RunningMarks::kSlotBytes, '\0');
    slot.replace(0, 6, "a b\n\"x");
    out << slot;
    std::string good(RunningMarks::kSlotBytes, '\0');
    good.replace(0, 6, "ok-001");
    out << good << "partial";
  }
  RunningMarks m;
  std::string error;
  ASSERT_TRUE(m.open(path, error)) << error;
  EXPECT_EQ(m.left_running(), (std::set<std::string>{"ok-001"}));
}

TEST(RunningMarks, ASymbolicLinkOrADirectoryIsRefusedNamingTheFile) {
  TempDir tmp;
  const std::string target = tmp.file("other"), path = tmp.file("jobs.db.running");
  std::ofstream(target) << "keep";
  ASSERT_EQ(symlink(target.c_str(), path.c_str()), 0);
  RunningMarks m;
  std::string error;
  EXPECT_FALSE(m.open(path, error));
  EXPECT_EQ(error, "cannot open the store's running-jobs file " + path + ": it is a symbolic link");
  std::string kept;
  std::ifstream(target) >> kept;
  EXPECT_EQ(kept, "keep");
  const std::string dir = tmp.file("dir.running");
  std::filesystem::create_directory(dir);
  RunningMarks d;
  EXPECT_FALSE(d.open(dir, error));
  EXPECT_NE(error.find(dir), std::string::npos) << error;
}

}  // namespace
}  // namespace impactsim::server
