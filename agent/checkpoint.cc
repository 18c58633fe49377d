#include "agent/checkpoint.h"

#include <cstdint>
#include <cstring>
#include <fstream>
#include <stdexcept>

#include "base/file_util.h"

namespace higher {
namespace {

constexpr char kCheckpointMagic[] = "HIGHER-CHECKPOINT/1\n";

// A section's name and size as they precede its bytes.
std::string SectionHeader(const std::string& name, uint64_t size) {
  auto size_of = [](uint64_t value) { return std::string(reinterpret_cast<const char*>(&value), 8); };
  return size_of(name.size()) + name + size_of(size);
}

}  // namespace


void WriteCheckpoint(const std::string& path, const CheckpointSections& sections) {
  AtomicFile file(path);
  uint64_t checksum = kChecksumStart;
  auto write = [&](const std::string& bytes) {
    checksum = Checksum(bytes.data(), bytes.size(), checksum);
    file.Write(bytes);
  };
  write(kCheckpointMagic);
  for (const auto& [name, bytes] : sections) {
    write(SectionHeader(name, bytes.size()));
    write(bytes);
  }
  file.Write(std::string(reinterpret_cast<const char*>(&checksum), 8));
  file.Commit();
}

std::map<std::string, std::string> ReadCheckpoint(const std::string& path) {
  // Magic and checksum first: a truncated or foreign file stops here.
  std::string bytes;
  if (!ReadFile(path, &bytes)) throw std::runtime_error(path + ": cannot open checkpoint");
  const size_t magic = std::strlen(kCheckpointMagic);
  if (bytes.size() < magic + 8 || bytes.compare(0, magic, kCheckpointMagic) != 0) {
    throw std::runtime_error(path + ": not a higher checkpoint (or another format version)");
  }
  uint64_t stored;
  std::memcpy(&stored, bytes.data() + bytes.size() - 8, 8);
  if (stored != Checksum(bytes.data(), bytes.size() - 8)) {
    throw std::runtime_error(path + ": checksum mismatch (the file is truncated or corrupted)");
  }

  return UnpackSections(std::string_view(bytes).substr(magic, bytes.size() - 8 - magic), path);
}

std::string ReadCheckpointMeta(const std::string& path) {
  constexpr uint64_t kMaxMetaBytes = 64 << 20;
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error(path + ": cannot open checkpoint");
  const size_t magic = std::strlen(kCheckpointMagic);
  std::string head(magic, '\0');
  uint64_t name_size = 0, size = 0;
  std::string name(4, '\0');
  in.read(head.data(), static_cast<std::streamsize>(magic));
  in.read(reinterpret_cast<char*>(&name_size), 8);
  if (!in || head != kCheckpointMagic || name_size != 4) throw std::runtime_error(path + ": not a higher checkpoint (or another format version)");
  in.read(name.data(), 4);
  in.read(reinterpret_cast<char*>(&size), 8);
  if (!in || name != "meta" || size > kMaxMetaBytes) throw std::runtime_error(path + ": no meta section first");
  std::string meta(size, '\0');
  in.read(meta.data(), static_cast<std::streamsize>(size));
  if (!in) throw std::runtime_error(path + ": truncated section header");
  return meta;
}

std::string PackSections(const CheckpointSections& sections) {
  std::string packed;
  for (const auto& [name, bytes] : sections) packed += SectionHeader(name, bytes.size()) + bytes;
  return packed;
}

std::map<std::string, std::string> UnpackSections(std::string_view bytes, const std::string& where) {
  // Each section's size checked against what is left.
  std::map<std::string, std::string> sections;
  size_t offset = 0;
  const size_t end = bytes.size();
  auto read_size = [&]() {
    if (offset + 8 > end) throw std::runtime_error(where + ": truncated section header");
    uint64_t size;
    std::memcpy(&size, bytes.data() + offset, 8);
    offset += 8;
    if (size > end - offset) throw std::runtime_error(where + ": section runs past the end");
    return size;
  };
  while (offset < end) {
    const uint64_t name_size = read_size();
    const std::string name(bytes.substr(offset, name_size));
    offset += name_size;
    const uint64_t size = read_size();
    sections[name] = std::string(bytes.substr(offset, size));
    offset += size;
  }
  return sections;
}

const std::string& RequireSection(const std::map<std::string, std::string>& sections, const std::string& name,
                                  const std::string& path) {
  const auto found = sections.find(name);
  if (found == sections.end()) throw std::runtime_error(path + ": checkpoint has no \"" + name + "\" section");
  return found->second;
}

}  // namespace higher
