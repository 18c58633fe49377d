// Checkpoint files: named byte sections and an FNV-1a checksum of everything before it, written
// atomically. A run's checkpoint.bin holds meta (JSON), tokenizer, learner, replay and the
// relabel source's state; an exported agent only the first three.
#pragma once

#include <cstddef>
#include <cstdint>
#include <map>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "base/bytes.h"

namespace higher {

// Checksum (FNV-1a, base/bytes.h) is the checkpoint's checksum.

using CheckpointSections = std::vector<std::pair<std::string, std::string>>;

// Writes magic, sections and checksum to a temporary file and renames it over `path`. The
// sections go to the file as they are (no packed copy: a 1M-state replay buffer is 185 MB).
void WriteCheckpoint(const std::string& path, const CheckpointSections& sections);
// Reads and checks a checkpoint; throws std::runtime_error naming the path and the fault
// (missing, another format, checksum mismatch, truncated section).
std::map<std::string, std::string> ReadCheckpoint(const std::string& path);
// Sections as one string, as a checkpoint holds them (a size-prefixed name, a size, the bytes):
// one rank's state inside rank 0's checkpoint. Unpack throws naming `where` on bad bytes.
std::string PackSections(const CheckpointSections& sections);
std::map<std::string, std::string> UnpackSections(std::string_view bytes, const std::string& where);
// The meta section of a checkpoint alone (the first section, as WriteCheckpoint writes it),
// without reading the rest: what a resume takes from its run before anything is allocated. The
// checksum is checked when the whole file is read. Throws std::runtime_error naming the path.
std::string ReadCheckpointMeta(const std::string& path);
// A section that must be present; throws std::runtime_error naming the path and the section.
const std::string& RequireSection(const std::map<std::string, std::string>& sections, const std::string& name,
                                  const std::string& path);

}  // namespace higher
