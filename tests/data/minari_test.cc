#include "data/minari.h"

#include <gtest/gtest.h>
#include <hdf5.h>

#include <filesystem>
#include <fstream>

#include <nlohmann/json.hpp>

#include "data/dataset_tools.h"
#include "data/records.h"

namespace higher {
namespace {

// Oracle-labelled episodes (with seeds and achieved lists) and unlabelled ones, in one file of
// the test's own (ctest runs the tests as parallel processes).
std::string MixedEpisodes(const std::string& test) {
  const std::string path = testing::TempDir() + "/minari_test_" + test + "_in.jsonl";
  AtomicFile out(path);
  GenerateOptions options;
  options.episodes = 6;
  options.policy = DataPolicy::kExpert;
  GenerateDataset(EnvConfig{}, options, &out, nullptr);
  options.policy = DataPolicy::kRandom;
  options.unlabelled = true;
  options.seed = 2;
  GenerateDataset(EnvConfig{}, options, &out, nullptr);
  out.Commit();
  return path;
}

std::vector<EpisodeRecord> Episodes(const std::string& path) {
  std::vector<EpisodeRecord> episodes;
  RecordReader reader(path, false);
  for (Record record; reader.Next(&record);) episodes.push_back(record.episode);
  return episodes;
}

TEST(Minari, ARoundTripKeepsEveryField) {
  const std::string in = MixedEpisodes("round_trip");
  const std::string dir = testing::TempDir() + "/minari_test_round_trip";
  std::filesystem::remove_all(dir);
  const MinariSummary written = ExportMinari(in, dir, "higher/test-v0");
  EXPECT_EQ(written.episodes, 12);
  const std::string back = testing::TempDir() + "/minari_test_back.jsonl";
  AtomicFile out(back);
  const MinariSummary read = ImportMinari(dir, &out);
  out.Commit();
  EXPECT_EQ(read.episodes, written.episodes);
  EXPECT_EQ(read.steps, written.steps);

  const std::vector<EpisodeRecord> before = Episodes(in), after = Episodes(back);
  ASSERT_EQ(after.size(), before.size());
  int unlabelled = 0;
  for (size_t i = 0; i < before.size(); ++i) {
    SCOPED_TRACE(i);
    EXPECT_EQ(after[i].num_blocks, before[i].num_blocks);
    EXPECT_EQ(after[i].colors, before[i].colors);
    EXPECT_EQ(after[i].seed, before[i].seed);
    EXPECT_EQ(after[i].instruction, before[i].instruction);
    EXPECT_EQ(after[i].goal, before[i].goal);
    EXPECT_EQ(after[i].states, before[i].states);  // float for float
    EXPECT_EQ(after[i].actions, before[i].actions);
    EXPECT_EQ(after[i].success, before[i].success);
    EXPECT_EQ(after[i].achieved, before[i].achieved);
    unlabelled += before[i].instruction.empty() ? 1 : 0;
  }
  EXPECT_EQ(unlabelled, 6);
}

// The file holds what Minari's layout documents, read here with HDF5 itself: the dataset's
// attributes, and per episode its attributes and five arrays of the documented shapes and types.
TEST(Minari, TheFileHasTheLayoutsDocumentedFields) {
  const std::string in = MixedEpisodes("layout");
  const std::string dir = testing::TempDir() + "/minari_test_layout";
  std::filesystem::remove_all(dir);
  ExportMinari(in, dir, "higher/test-v0");
  const std::vector<EpisodeRecord> episodes = Episodes(in);

  const hid_t file = H5Fopen((dir + "/data/main_data.hdf5").c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  ASSERT_GE(file, 0);
  auto integer = [](hid_t object, const char* name) {
    int64_t value = -1;
    const hid_t attribute = H5Aopen(object, name, H5P_DEFAULT);
    EXPECT_GE(attribute, 0) << name;
    H5Aread(attribute, H5T_NATIVE_INT64, &value);
    H5Aclose(attribute);
    return value;
  };
  auto text = [](hid_t object, const char* name) {
    const hid_t attribute = H5Aopen(object, name, H5P_DEFAULT);
    EXPECT_GE(attribute, 0) << name;
    // Read as h5py writes and reads str: variable length, UTF-8 (HDF5 does not convert
    // between ASCII and UTF-8 strings).
    const hid_t type = H5Tcopy(H5T_C_S1);
    H5Tset_size(type, H5T_VARIABLE);
    H5Tset_cset(type, H5T_CSET_UTF8);
    char* chars = nullptr;
    EXPECT_GE(H5Aread(attribute, type, &chars), 0) << name;
    std::string value = chars != nullptr ? chars : "";
    H5free_memory(chars);
    H5Tclose(type);
    H5Aclose(attribute);
    return value;
  };
  EXPECT_EQ(integer(file, "total_episodes"), 12);
  int64_t steps = 0;
  for (const EpisodeRecord& e : episodes) steps += e.steps();
  EXPECT_EQ(integer(file, "total_steps"), steps);
  EXPECT_EQ(text(file, "dataset_id"), "higher/test-v0");
  EXPECT_EQ(text(file, "minari_version"), kMinariVersion);
  const nlohmann::json observation_space = nlohmann::json::parse(text(file, "observation_space"));
  EXPECT_EQ(observation_space["type"], "Box");
  EXPECT_EQ(observation_space["dtype"], "float32");
  EXPECT_EQ(observation_space["shape"], nlohmann::json::array({ObservationSize(3)}));
  EXPECT_EQ(observation_space["low"].size(), static_cast<size_t>(ObservationSize(3)));
  const nlohmann::json action_space = nlohmann::json::parse(text(file, "action_space"));
  EXPECT_EQ(action_space["type"], "Discrete");
  EXPECT_EQ(action_space["n"], 24);
  EXPECT_EQ(action_space["start"], 0);

  for (int i = 0; i < 12; ++i) {
    SCOPED_TRACE(i);
    const hid_t group = H5Gopen2(file, ("episode_" + std::to_string(i)).c_str(), H5P_DEFAULT);
    ASSERT_GE(group, 0);
    const int64_t t = episodes[i].steps();
    EXPECT_EQ(integer(group, "id"), i);
    EXPECT_EQ(integer(group, "total_steps"), t);
    EXPECT_EQ(text(group, "instruction"), episodes[i].instruction);
    const struct { const char* name; H5T_class_t type; std::vector<hsize_t> shape; } arrays[] = {
        {"observations", H5T_FLOAT, {static_cast<hsize_t>(t + 1), static_cast<hsize_t>(ObservationSize(3))}},
        {"actions", H5T_INTEGER, {static_cast<hsize_t>(t)}},
        {"rewards", H5T_FLOAT, {static_cast<hsize_t>(t)}},
        {"terminations", H5T_ENUM, {static_cast<hsize_t>(t)}},  // numpy bool, as h5py writes it
        {"truncations", H5T_ENUM, {static_cast<hsize_t>(t)}}};
    for (const auto& array : arrays) {
      SCOPED_TRACE(array.name);
      const hid_t dataset = H5Dopen2(group, array.name, H5P_DEFAULT);
      ASSERT_GE(dataset, 0);
      const hid_t type = H5Dget_type(dataset), space = H5Dget_space(dataset);
      EXPECT_EQ(H5Tget_class(type), array.type);
      std::vector<hsize_t> shape(H5Sget_simple_extent_ndims(space));
      H5Sget_simple_extent_dims(space, shape.data(), nullptr);
      EXPECT_EQ(shape, array.shape);
      H5Sclose(space);
      H5Tclose(type);
      H5Dclose(dataset);
    }
    H5Gclose(group);
  }
  H5Fclose(file);
}

TEST(Minari, AForeignOrBrokenFileIsNamed) {
  const std::string dir = testing::TempDir() + "/minari_test_broken";
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir + "/data");
  std::ofstream(dir + "/data/main_data.hdf5") << "not hdf5";
  AtomicFile out(testing::TempDir() + "/minari_test_broken.jsonl");
  try {
    ImportMinari(dir, &out);
    FAIL() << "a text file was read as a dataset";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("main_data.hdf5: not an HDF5 file"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace higher
