// Headless pictures of the block world: an OSMesa context and MuJoCo's own mjr_* renderer.
#pragma once

#include <cstdint>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "envs/block_world.h"
#include "base/file_util.h"

namespace higher {

struct RenderError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// RGB pixels, top row first.
struct Image {
  int width = 0;
  int height = 0;
  std::vector<uint8_t> rgb;
};

class Renderer {
 public:
  // Creates the GL context and MuJoCo's render context for the model; throws RenderError.
  Renderer(const WorldModel& model, int width, int height);
  ~Renderer();
  Renderer(const Renderer&) = delete;
  Renderer& operator=(const Renderer&) = delete;

  // Renders the world from the front camera, with its block colours, `overlay` (if not empty)
  // in the top-left corner and `status` (if not empty) in the bottom-left, in MuJoCo's font.
  Image Render(BlockWorld& world, const std::string& overlay, const std::string& status = "");

 private:
  struct Context;
  std::unique_ptr<Context> context_;
};

// An 8-bit RGB PNG of the image, in memory.
std::string EncodePng(const Image& image);
// Writes the PNG through a temporary file and a rename; throws FileError or RenderError.
void WritePng(const std::string& path, const Image& image);
// An animated, looping GIF (giflib) of frames of one size, each shown `delay_cs` hundredths of a
// second (the last `last_delay_cs`), each with its own 256-colour palette.
std::string EncodeGif(const std::vector<Image>& frames, int delay_cs, int last_delay_cs);
// Writes the GIF through a temporary file and a rename; throws FileError or RenderError.
void WriteGif(const std::string& path, const std::vector<Image>& frames, int delay_cs, int last_delay_cs);

}  // namespace higher
