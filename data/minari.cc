#include "data/minari.h"

#include <hdf5.h>
#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <stdexcept>
#include <vector>

#include <nlohmann/json.hpp>

#include "data/records.h"
#include "envs/block_world.h"
#include "envs/goal.h"

namespace higher {
namespace {

// An HDF5 identifier closed when it goes out of scope.
class Handle {
 public:
  Handle(hid_t id, herr_t (*close)(hid_t)) : id_(id), close_(close) {}
  ~Handle() {
    if (id_ >= 0) close_(id_);
  }
  Handle(Handle&& other) noexcept : id_(other.id_), close_(other.close_) { other.id_ = -1; }
  Handle(const Handle&) = delete;
  Handle& operator=(const Handle&) = delete;
  hid_t get() const { return id_; }
  bool ok() const { return id_ >= 0; }

 private:
  hid_t id_;
  herr_t (*close_)(hid_t);
};

// HDF5 prints its own error stack by default; this code says what went wrong itself.
void SilenceHdf5() { H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr); }

void Check(herr_t status, const std::string& what) {
  if (status < 0) throw std::runtime_error(what);
}

// numpy's bool as h5py stores it: an 8-bit enum of FALSE and TRUE.
Handle BoolType() {
  Handle type(H5Tenum_create(H5T_NATIVE_INT8), H5Tclose);
  int8_t value = 0;
  H5Tenum_insert(type.get(), "FALSE", &value);
  value = 1;
  H5Tenum_insert(type.get(), "TRUE", &value);
  return type;
}

Handle Utf8StringType() {
  Handle type(H5Tcopy(H5T_C_S1), H5Tclose);
  H5Tset_size(type.get(), H5T_VARIABLE);
  H5Tset_cset(type.get(), H5T_CSET_UTF8);
  return type;
}

// ---- Writing --------------------------------------------------------------------------------

void WriteAttribute(hid_t object, const char* name, hid_t type, const void* value, const std::string& where) {
  Handle space(H5Screate(H5S_SCALAR), H5Sclose);
  Handle attribute(H5Acreate2(object, name, type, space.get(), H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
  if (!attribute.ok() || H5Awrite(attribute.get(), type, value) < 0) {
    throw std::runtime_error(where + ": cannot write attribute " + name);
  }
}

void WriteString(hid_t object, const char* name, const std::string& text, const std::string& where) {
  const Handle type = Utf8StringType();
  const char* chars = text.c_str();
  WriteAttribute(object, name, type.get(), &chars, where);
}

void WriteDataset(hid_t group, const char* name, hid_t type, const std::vector<hsize_t>& dims, const void* data,
                  const std::string& where) {
  Handle space(H5Screate_simple(static_cast<int>(dims.size()), dims.data(), nullptr), H5Sclose);
  Handle dataset(H5Dcreate2(group, name, type, space.get(), H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Dclose);
  if (!dataset.ok() || H5Dwrite(dataset.get(), type, H5S_ALL, H5S_ALL, H5P_DEFAULT, data) < 0) {
    throw std::runtime_error(where + ": cannot write " + name);
  }
}

// Minari's serialized spaces (minari/serialization.py): a Box of the observation vector and a
// Discrete of the pushes.
std::string ObservationSpace(int num_blocks) {
  const int size = ObservationSize(num_blocks);
  std::vector<double> low(size, 0.0), high(size, 1.0);
  for (int i = 0; i < size; ++i) {
    const bool position = i >= num_blocks * kFloatsPerBlock || i % kFloatsPerBlock < 2;
    if (position) low[i] = -kMaxRecordCoordinate, high[i] = kMaxRecordCoordinate;
  }
  return nlohmann::json{{"type", "Box"}, {"dtype", "float32"}, {"shape", {size}}, {"low", low}, {"high", high}}.dump();
}

std::string ActionSpace(int num_blocks) {
  return nlohmann::json{{"type", "Discrete"}, {"dtype", "int64"}, {"start", 0}, {"n", num_blocks * kNumDirections}}.dump();
}

void WriteEpisode(hid_t file, int64_t index, const EpisodeRecord& episode, const std::string& where) {
  const std::string name = "episode_" + std::to_string(index);
  Handle group(H5Gcreate2(file, name.c_str(), H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose);
  if (!group.ok()) throw std::runtime_error(where + ": cannot create " + name);
  const std::string at = where + ": " + name;
  // Minari's attributes, then the instruction and what the oracle saw.
  const int64_t steps = episode.steps();
  WriteAttribute(group.get(), "id", H5T_NATIVE_INT64, &index, at);
  WriteAttribute(group.get(), "total_steps", H5T_NATIVE_INT64, &steps, at);
  if (episode.seed) WriteAttribute(group.get(), "seed", H5T_NATIVE_UINT64, &*episode.seed, at);
  WriteString(group.get(), "instruction", episode.instruction, at);
  if (!episode.achieved.empty()) WriteString(group.get(), "achieved", nlohmann::json(episode.achieved).dump(), at);

  // The arrays: T + 1 observations, T of everything else; the last step ends the episode.
  const hsize_t t = static_cast<hsize_t>(steps), size = static_cast<hsize_t>(ObservationSize(episode.num_blocks));
  WriteDataset(group.get(), "observations", H5T_NATIVE_FLOAT, {t + 1, size}, episode.states.data(), at);
  const std::vector<int64_t> actions(episode.actions.begin(), episode.actions.end());
  WriteDataset(group.get(), "actions", H5T_NATIVE_INT64, {t}, actions.data(), at);
  std::vector<double> rewards(t, 0.0);
  std::vector<int8_t> terminations(t, 0), truncations(t, 0);
  if (episode.success) {
    rewards.back() = 1.0;
    terminations.back() = 1;
  } else {
    truncations.back() = 1;
  }
  WriteDataset(group.get(), "rewards", H5T_NATIVE_DOUBLE, {t}, rewards.data(), at);
  const Handle boolean = BoolType();
  WriteDataset(group.get(), "terminations", boolean.get(), {t}, terminations.data(), at);
  WriteDataset(group.get(), "truncations", boolean.get(), {t}, truncations.data(), at);
}

// ---- Reading --------------------------------------------------------------------------------

bool HasAttribute(hid_t object, const char* name) { return H5Aexists(object, name) > 0; }

template <typename T>
T ReadNumber(hid_t object, const char* name, hid_t memory_type, const std::string& where) {
  Handle attribute(H5Aopen(object, name, H5P_DEFAULT), H5Aclose);
  T value = 0;
  if (!attribute.ok() || H5Aread(attribute.get(), memory_type, &value) < 0) {
    throw std::runtime_error(where + ": expected an integer attribute " + name);
  }
  return value;
}
int64_t ReadInt(hid_t object, const char* name, const std::string& where) {
  return ReadNumber<int64_t>(object, name, H5T_NATIVE_INT64, where);
}

std::string ReadString(hid_t object, const char* name, const std::string& where) {
  Handle attribute(H5Aopen(object, name, H5P_DEFAULT), H5Aclose);
  Handle stored(attribute.ok() ? H5Aget_type(attribute.get()) : -1, H5Tclose);
  if (!stored.ok() || H5Tget_class(stored.get()) != H5T_STRING) {
    throw std::runtime_error(where + ": expected a string attribute " + name);
  }
  if (H5Tis_variable_str(stored.get()) > 0) {
    const Handle type = Utf8StringType();
    char* chars = nullptr;
    Check(H5Aread(attribute.get(), type.get(), &chars), where + ": cannot read " + name);
    std::string text = chars != nullptr ? chars : "";
    H5free_memory(chars);
    return text;
  }
  std::string text(H5Tget_size(stored.get()), '\0');
  Check(H5Aread(attribute.get(), stored.get(), text.data()), where + ": cannot read " + name);
  return text.substr(0, text.find('\0'));
}

// A dataset's shape, checked against what is expected (-1: any).
std::vector<hsize_t> Shape(hid_t dataset, const std::vector<int64_t>& expected, const std::string& where) {
  Handle space(H5Dget_space(dataset), H5Sclose);
  const int rank = H5Sget_simple_extent_ndims(space.get());
  std::vector<hsize_t> dims(rank > 0 ? rank : 0);
  if (rank > 0) H5Sget_simple_extent_dims(space.get(), dims.data(), nullptr);
  bool fits = dims.size() == expected.size();
  for (size_t i = 0; fits && i < dims.size(); ++i) fits = expected[i] < 0 || static_cast<int64_t>(dims[i]) == expected[i];
  if (!fits) {
    std::string want, got;
    for (int64_t e : expected) want += (want.empty() ? "" : " x ") + (e < 0 ? std::string("any") : std::to_string(e));
    for (hsize_t d : dims) got += (got.empty() ? "" : " x ") + std::to_string(d);
    throw std::runtime_error(where + ": expected shape " + want + ", got " + (got.empty() ? "a scalar" : got));
  }
  return dims;
}

template <typename T>
std::vector<T> ReadArray(hid_t group, const char* name, hid_t memory_type, const std::vector<int64_t>& expected,
                         const std::string& where) {
  const std::string at = where + "/" + name;
  Handle dataset(H5Dopen2(group, name, H5P_DEFAULT), H5Dclose);
  if (!dataset.ok()) throw std::runtime_error(at + ": missing");
  const std::vector<hsize_t> dims = Shape(dataset.get(), expected, at);
  size_t count = 1;
  for (hsize_t d : dims) count *= d;
  std::vector<T> values(count);
  if (count > 0 && H5Dread(dataset.get(), memory_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, values.data()) < 0) {
    throw std::runtime_error(at + ": cannot be read as " + (memory_type == H5T_NATIVE_FLOAT ? "numbers" : "integers"));
  }
  return values;
}

// A bool array as h5py writes it (the FALSE/TRUE enum) or as integers.
std::vector<int8_t> ReadFlags(hid_t group, const char* name, int64_t length, const std::string& where) {
  Handle dataset(H5Dopen2(group, name, H5P_DEFAULT), H5Dclose);
  Handle stored(dataset.ok() ? H5Dget_type(dataset.get()) : -1, H5Tclose);
  const bool enumerated = stored.ok() && H5Tget_class(stored.get()) == H5T_ENUM;
  const Handle boolean = BoolType();
  return ReadArray<int8_t>(group, name, enumerated ? boolean.get() : H5T_NATIVE_INT8, {length}, where);
}

EpisodeRecord ReadEpisode(hid_t file, int64_t index, int num_blocks, const std::string& path) {
  const std::string name = "episode_" + std::to_string(index);
  const std::string where = path + ": " + name;
  Handle group(H5Gopen2(file, name.c_str(), H5P_DEFAULT), H5Gclose);
  if (!group.ok()) throw std::runtime_error(where + ": missing (the file says it holds more episodes)");
  EpisodeRecord episode;
  episode.num_blocks = num_blocks;
  const int64_t steps = ReadInt(group.get(), "total_steps", where);
  if (steps < 1) throw std::runtime_error(where + ": total_steps is " + std::to_string(steps) + " (expected at least 1)");
  if (HasAttribute(group.get(), "seed")) episode.seed = ReadNumber<uint64_t>(group.get(), "seed", H5T_NATIVE_UINT64, where);
  if (HasAttribute(group.get(), "instruction")) episode.instruction = ReadString(group.get(), "instruction", where);
  if (HasAttribute(group.get(), "achieved")) {
    const nlohmann::json achieved = nlohmann::json::parse(ReadString(group.get(), "achieved", where), nullptr, false);
    if (!achieved.is_array()) throw std::runtime_error(where + ": attribute achieved: expected a JSON array of instructions");
    for (const nlohmann::json& text : achieved) {
      if (!text.is_string()) throw std::runtime_error(where + ": attribute achieved: expected strings");
      episode.achieved.push_back(text.get<std::string>());
    }
  }
  episode.states = ReadArray<float>(group.get(), "observations", H5T_NATIVE_FLOAT, {steps + 1, ObservationSize(num_blocks)}, where);
  // The scene's colours, by slot: the one-hot colours of the first observation.
  WorldState first;
  if (const std::string problem = DecodeObservation(episode.states.data(), num_blocks, &first); !problem.empty()) {
    throw std::runtime_error(where + "/observations[0]: " + problem);
  }
  episode.colors.assign(first.colors.begin(), first.colors.begin() + num_blocks);
  for (const int64_t action : ReadArray<int64_t>(group.get(), "actions", H5T_NATIVE_INT64, {steps}, where)) {
    episode.actions.push_back(static_cast<int>(std::clamp<int64_t>(action, -1, num_blocks * kNumDirections)));
  }
  const std::vector<int8_t> terminations = ReadFlags(group.get(), "terminations", steps, where);
  episode.success = terminations.back() != 0;
  return episode;
}

}  // namespace

MinariSummary ExportMinari(const std::string& jsonl, const std::string& dir, const std::string& dataset_id) {
  SilenceHdf5();
  namespace fs = std::filesystem;
  const fs::path data = fs::path(dir) / "data";
  std::error_code error;
  fs::create_directories(data, error);
  if (error) throw std::runtime_error(data.string() + ": cannot create (" + error.message() + ")");
  const std::string final_path = (data / "main_data.hdf5").string();
  const std::string temporary = final_path + ".tmp." + std::to_string(getpid());
  MinariSummary summary;
  int num_blocks = 0;
  {
    Handle file(H5Fcreate(temporary.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT), H5Fclose);
    if (!file.ok()) throw std::runtime_error(temporary + ": cannot create");
    try {
      // Every episode record in turn (pairs are not episodes, and are refused by line).
      RecordReader reader(jsonl, false);
      for (Record record; reader.Next(&record);) {
        const std::string where = jsonl + ":" + std::to_string(reader.line());
        if (record.kind != Record::Kind::kEpisode) throw std::runtime_error(where + ": a pair record; Minari holds episodes");
        if (num_blocks == 0) num_blocks = record.episode.num_blocks;
        if (record.episode.num_blocks != num_blocks) {
          throw std::runtime_error(where + ": an episode of " + std::to_string(record.episode.num_blocks) +
                                   " blocks after episodes of " + std::to_string(num_blocks) +
                                   " (a Minari dataset has one observation space)");
        }
        WriteEpisode(file.get(), summary.episodes++, record.episode, temporary);
        summary.steps += record.episode.steps();
      }
      if (summary.episodes == 0) throw std::runtime_error(jsonl + ": no episode records");
      // The dataset's metadata, as Minari keeps it: file attributes.
      WriteAttribute(file.get(), "total_episodes", H5T_NATIVE_INT64, &summary.episodes, temporary);
      WriteAttribute(file.get(), "total_steps", H5T_NATIVE_INT64, &summary.steps, temporary);
      WriteString(file.get(), "dataset_id", dataset_id, temporary);
      WriteString(file.get(), "minari_version", kMinariVersion, temporary);
      WriteString(file.get(), "observation_space", ObservationSpace(num_blocks), temporary);
      WriteString(file.get(), "action_space", ActionSpace(num_blocks), temporary);
      WriteString(file.get(), "author", "higher data export", temporary);
      WriteString(file.get(), "higher_format", kEpisodeFormat, temporary);
      const int64_t blocks = num_blocks;
      WriteAttribute(file.get(), "higher_num_blocks", H5T_NATIVE_INT64, &blocks, temporary);
    } catch (...) {
      fs::remove(temporary, error);
      throw;
    }
  }
  fs::rename(temporary, final_path, error);
  if (error) {
    fs::remove(temporary, error);
    throw std::runtime_error(final_path + ": cannot write (" + error.message() + ")");
  }
  return summary;
}

MinariSummary ImportMinari(const std::string& path, AtomicFile* out) {
  SilenceHdf5();
  namespace fs = std::filesystem;
  std::string file_path = path;
  if (fs::is_directory(fs::path(path) / "data")) file_path = (fs::path(path) / "data" / "main_data.hdf5").string();
  else if (fs::is_directory(path)) file_path = (fs::path(path) / "main_data.hdf5").string();
  if (!fs::exists(file_path)) throw std::runtime_error(file_path + ": no Minari dataset there (main_data.hdf5)");
  Handle file(H5Fopen(file_path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), H5Fclose);
  if (!file.ok()) throw std::runtime_error(file_path + ": not an HDF5 file");

  // The block count: the observation space's size is 7 per block plus the pusher's 2.
  const int64_t episodes = ReadInt(file.get(), "total_episodes", file_path);
  const nlohmann::json space = nlohmann::json::parse(ReadString(file.get(), "observation_space", file_path), nullptr, false);
  int num_blocks = 0;
  if (space.is_object() && space.value("type", "") == "Box" && space.contains("shape") && space["shape"].size() == 1) {
    const int size = space["shape"][0].get<int>();
    for (int n = 2; n <= kMaxBlocks; ++n) num_blocks = ObservationSize(n) == size ? n : num_blocks;
  }
  if (num_blocks == 0) {
    throw std::runtime_error(file_path + ": observation_space: expected a Box of this world's observation vector (" +
                             std::to_string(ObservationSize(2)) + " to " + std::to_string(ObservationSize(kMaxBlocks)) +
                             " floats: 2 to 5 blocks)");
  }
  // Each episode back to a record, checked as any record line is.
  MinariSummary summary;
  for (int64_t i = 0; i < episodes; ++i) {
    const EpisodeRecord episode = ReadEpisode(file.get(), i, num_blocks, file_path);
    Record record;
    const std::string line = EpisodeToJson(episode);
    if (const std::string problem = ParseRecord(line, &record); !problem.empty()) {
      throw std::runtime_error(file_path + ": episode_" + std::to_string(i) + ": " + problem);
    }
    out->Write(line + "\n");
    ++summary.episodes;
    summary.steps += episode.steps();
  }
  return summary;
}

}  // namespace higher
