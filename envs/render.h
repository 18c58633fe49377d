// Headless pictures of the block world: an OSMesa context and MuJoCo's own mjr_* renderer.
#pragma once

#include <cstdint>
#include <functional>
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

// The caption lines of a frame: `overlay`'s, then `status`'s, each wrapped to max_width (pixels,
// in the font's character widths), as many as fit in max_height at line_height each with the
// band's padding. Where two lines fit, the status keeps one; a text cut short ends in "...".
std::vector<std::string> CaptionLines(const std::string& overlay, const std::string& status, int max_width,
                                      int max_height, int line_height,
                                      const std::function<int(unsigned char)>& width_of);

class Renderer {
 public:
  // Creates the GL context and MuJoCo's render context for the model; throws RenderError.
  Renderer(const WorldModel& model, int width, int height);
  ~Renderer();
  Renderer(const Renderer&) = delete;
  Renderer& operator=(const Renderer&) = delete;

  // Renders the world from the front camera, with its block colours. `overlay` and `status`
  // (each if not empty: the instruction, then what happens) are captions on a band below the
  // scene, in MuJoCo's font, that takes at most a fifth of the frame (CaptionLines): the scene
  // draws above it, so no caption covers a block. One line fits from 120 pixels of height, two
  // from 220; below 120 the frame is the scene alone.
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
