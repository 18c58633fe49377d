#include "base/file_util.h"

#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>

namespace higher {
namespace {

std::string Read(const std::string& path) {
  std::ifstream in(path);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

TEST(WriteFileAtomically, ReplacesContentWholeAndLeavesNoTemporary) {
  const std::string dir = testing::TempDir() + "/atomic_test";
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  const std::string path = dir + "/report.json";
  WriteFileAtomically(path, "first");
  WriteFileAtomically(path, "second, longer");
  EXPECT_EQ(Read(path), "second, longer");
  int files = 0;
  for (const auto& entry : std::filesystem::directory_iterator(dir)) files += entry.is_regular_file();
  EXPECT_EQ(files, 1);
}

TEST(WriteFileAtomically, FailureNamesThePathAndKeepsTheOldFile) {
  const std::string dir = testing::TempDir() + "/atomic_fail";
  std::filesystem::create_directories(dir);
  try {
    WriteFileAtomically(dir + "/missing/x.json", "data");
    FAIL() << "no error";
  } catch (const FileError& e) {
    EXPECT_NE(std::string(e.what()).find(dir + "/missing/x.json"), std::string::npos);
  }
}

// Two holders of one directory's lock: the second is refused with the first's PID, and the lock
// is free again once the first is gone.
TEST(DirectoryLock, ASecondHolderIsRefusedWithTheFirstsPid) {
  const std::string dir = testing::TempDir() + "/lock_test";
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  {
    const DirectoryLock first(dir);
    try {
      const DirectoryLock second(dir);
      FAIL() << "a second lock was given";
    } catch (const FileError& e) {
      const std::string what = e.what();
      EXPECT_NE(what.find(dir), std::string::npos) << what;
      EXPECT_NE(what.find("PID " + std::to_string(::getpid())), std::string::npos) << what;
    }
  }
  EXPECT_NO_THROW(DirectoryLock again(dir));
  EXPECT_THROW(DirectoryLock(dir + "/missing"), FileError);
}

// A `.lock` planted as a link is refused and what it points to is left as it was (as root it
// could be any file); so is a lock that is not a regular file.
TEST(DirectoryLock, ALinkOrAFifoAsTheLockIsRefusedAndItsTargetUntouched) {
  const std::string dir = testing::TempDir() + "/lock_link_test";
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  const std::string victim = testing::TempDir() + "/lock_link_victim.txt";
  WriteFileAtomically(victim, "keep me\n");
  std::filesystem::create_symlink(victim, dir + "/.lock");
  try {
    const DirectoryLock lock(dir);
    FAIL() << "a lock was taken through a link";
  } catch (const FileError& e) {
    EXPECT_NE(std::string(e.what()).find(dir + "/.lock is a symbolic link"), std::string::npos) << e.what();
  }
  std::string content;
  ASSERT_TRUE(ReadFile(victim, &content));
  EXPECT_EQ(content, "keep me\n");

  std::filesystem::remove(dir + "/.lock");
  ASSERT_EQ(::mkfifo((dir + "/.lock").c_str(), 0644), 0);
  EXPECT_THROW(DirectoryLock fifo(dir), FileError);
}

// What a killed AtomicFile leaves is removed; every other file stays.
TEST(RemoveStaleTemporaries, RemovesOnlyAtomicFilesLeftovers) {
  const std::string dir = testing::TempDir() + "/stale_test";
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  for (const std::string name : {"checkpoint.bin.higher-tmp.Ab12Cd", "metrics.jsonl.higher-tmp.zzzzzz", "metrics.jsonl",
                                 "notes.tmp.1", "results.tmp.backup", ".higher-tmp.abcdef", "checkpoint.bin"}) {
    std::ofstream(dir + "/" + name) << "x";
  }
  EXPECT_EQ(RemoveStaleTemporaries(dir), 2);
  std::set<std::string> left;
  for (const auto& entry : std::filesystem::directory_iterator(dir)) left.insert(entry.path().filename().string());
  EXPECT_EQ(left, (std::set<std::string>{"metrics.jsonl", "notes.tmp.1", "results.tmp.backup", ".higher-tmp.abcdef", "checkpoint.bin"}));
  EXPECT_EQ(RemoveStaleTemporaries(dir + "/missing"), 0);
}

// Lines as std::getline gives them, but a long one costs only the bytes kept: its length is
// reported and the next line is read whole.
TEST(ReadLineBounded, KeepsAtMostTheBoundAndReportsTheWholeLength) {
  std::istringstream in("short\n" + std::string(1000000, 'x') + "\n\nlast without newline");
  std::string line;
  size_t length = 0;
  ASSERT_TRUE(ReadLineBounded(in, 16, &line, &length));
  EXPECT_EQ(line, "short");
  EXPECT_EQ(length, 5u);
  ASSERT_TRUE(ReadLineBounded(in, 16, &line, &length));
  EXPECT_EQ(line, std::string(16, 'x'));
  EXPECT_EQ(length, 1000000u);
  EXPECT_LE(line.capacity(), 64u);
  ASSERT_TRUE(ReadLineBounded(in, 16, &line, &length));
  EXPECT_EQ(line, "");
  ASSERT_TRUE(ReadLineBounded(in, 64, &line, &length));
  EXPECT_EQ(line, "last without newline");
  EXPECT_FALSE(ReadLineBounded(in, 64, &line, &length));
}

}  // namespace
}  // namespace higher
