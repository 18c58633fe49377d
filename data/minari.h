// Datasets that travel: episode records as a Minari dataset (Farama's offline-RL standard, HDF5),
// and back. The layout is Minari 0.4's: DIR/data/main_data.hdf5 with the dataset's metadata as
// file attributes and one group `episode_<i>` per episode, holding `observations` (T + 1 rows),
// `actions`, `rewards`, `terminations` and `truncations` (T each). What Minari has no field for
// is an attribute of the episode's group: its `instruction` (empty: unlabelled), `colors`,
// `achieved` (JSON) and, when known, `seed`. docs/data-format.md lists every field.
#pragma once

#include <cstdint>
#include <string>

#include "base/file_util.h"

namespace higher {

constexpr const char* kMinariVersion = "0.4.3";  // the layout followed (minari_version)

struct MinariSummary {
  int64_t episodes = 0;
  int64_t steps = 0;
};

// Writes the episode records of `jsonl` to DIR/data/main_data.hdf5 (a temporary renamed when
// complete). `dataset_id` is Minari's (e.g. "higher/blocks-play-v0"). Throws std::runtime_error
// naming FILE:LINE for a bad or pair record, and for episodes of mixed block counts.
MinariSummary ExportMinari(const std::string& jsonl, const std::string& dir, const std::string& dataset_id);

// Reads a Minari dataset (DIR, DIR/data or the main_data.hdf5 file) whose observations and
// actions are this world's, and writes one episode record a line to `out`. Throws
// std::runtime_error naming the file, the episode group and the field that is wrong.
MinariSummary ImportMinari(const std::string& path, AtomicFile* out);

}  // namespace higher
