// Checkpoint files: named byte sections and an FNV-1a checksum of everything before it, written
// atomically. A run's checkpoint.bin holds meta (JSON), tokenizer, learner, replay and the
// relabel source's state; an exported agent only the first three.
#pragma once

#include <map>
#include <string>
#include <utility>
#include <vector>

namespace higher {

using CheckpointSections = std::vector<std::pair<std::string, std::string>>;

// Writes magic, sections and checksum to a temporary file and renames it over `path`. The
// sections go to the file as they are (no packed copy: a 1M-state replay buffer is 185 MB).
void WriteCheckpoint(const std::string& path, const CheckpointSections& sections);
// Reads and checks a checkpoint; throws std::runtime_error naming the path and the fault
// (missing, another format, checksum mismatch, truncated section).
std::map<std::string, std::string> ReadCheckpoint(const std::string& path);
// A section that must be present; throws std::runtime_error naming the path and the section.
const std::string& RequireSection(const std::map<std::string, std::string>& sections, const std::string& name,
                                  const std::string& path);

}  // namespace higher
