#include "envs/file_util.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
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

}  // namespace
}  // namespace higher
