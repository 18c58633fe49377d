#include "envs/render.h"

#include <GL/osmesa.h>
#include <gif_lib.h>
#include <png.h>

#include <algorithm>
#include <sstream>

#include "base/file_util.h"
#include "base/text_util.h"

namespace higher {
namespace {

constexpr int kMaxGeoms = 200;  // scene capacity: table, walls, blocks, pusher, decorations
constexpr int kTextMargin = 16;  // pixels of a frame's width MuJoCo's overlay keeps beside its text
// A caption line takes the font's height and kLineGap; the band kBandPadding more, half above
// its lines and half below.
constexpr int kLineGap = 2;
constexpr int kBandPadding = 4;

// Display colours of the palette, in Color order.
constexpr float kPaletteRgba[kNumColors][4] = {
    {0.85f, 0.15f, 0.15f, 1}, {0.15f, 0.7f, 0.2f, 1}, {0.15f, 0.35f, 0.9f, 1},
    {0.95f, 0.85f, 0.1f, 1},  {0.6f, 0.2f, 0.75f, 1}};

}  // namespace

std::vector<std::string> CaptionLines(const std::string& overlay, const std::string& status, int max_width,
                                      int max_height, int line_height,
                                      const std::function<int(unsigned char)>& width_of) {
  // Each text wrapped to the width.
  auto wrap = [&](const std::string& text) {
    std::vector<std::string> lines;
    std::istringstream wrapped(WrapToWidth(text, max_width, width_of));
    for (std::string line; std::getline(wrapped, line);) lines.push_back(line);
    return lines;
  };
  std::vector<std::string> instruction = wrap(overlay), step = wrap(status);
  // As many lines as the band holds: the instruction's first, leaving one for the status where
  // two fit; a text cut short ends in "...".
  const int fit = std::max(0, (max_height - kBandPadding) / std::max(1, line_height));
  const int for_instruction =
      std::min(static_cast<int>(instruction.size()), step.empty() || fit < 2 ? fit : fit - 1);
  const int for_status = std::min(static_cast<int>(step.size()), fit - for_instruction);
  auto cut = [&](std::vector<std::string>* lines, int keep) {
    if (static_cast<int>(lines->size()) <= keep) return;
    lines->resize(keep);
    if (keep == 0) return;
    std::string& last = lines->back();
    while (!last.empty() && WrapToWidth(last + "...", max_width, width_of).find('\n') != std::string::npos) last.pop_back();
    last += "...";
  };
  cut(&instruction, for_instruction);
  cut(&step, for_status);
  instruction.insert(instruction.end(), step.begin(), step.end());
  return instruction;
}

struct Renderer::Context {
  OSMesaContext gl = nullptr;
  std::vector<unsigned char> gl_buffer;  // OSMesa's default framebuffer (unused by mjr)
  mjvScene scene;
  mjvCamera camera;
  mjvOption option;
  mjrContext render;
  mjrRect viewport{0, 0, 0, 0};
  const WorldModel* model = nullptr;
};

Renderer::Renderer(const WorldModel& model, int width, int height)
    : context_(std::make_unique<Context>()) {
  const mjModel* m = model.model();
  if (width < 16 || height < 16 || width > m->vis.global.offwidth ||
      height > m->vis.global.offheight) {
    throw RenderError("render size " + std::to_string(width) + "x" + std::to_string(height) +
                      " outside 16x16.." + std::to_string(m->vis.global.offwidth) + "x" +
                      std::to_string(m->vis.global.offheight));
  }
  Context& c = *context_;
  c.model = &model;

  // An OSMesa context made current: software OpenGL, no display needed.
  c.gl = OSMesaCreateContextExt(OSMESA_RGBA, 24, 8, 0, nullptr);
  if (c.gl == nullptr) throw RenderError("OSMesa: cannot create a GL context");
  c.gl_buffer.resize(static_cast<size_t>(width) * height * 4);
  if (!OSMesaMakeCurrent(c.gl, c.gl_buffer.data(), GL_UNSIGNED_BYTE, width, height)) {
    OSMesaDestroyContext(c.gl);
    throw RenderError("OSMesa: cannot make the GL context current");
  }

  // MuJoCo's abstract scene and its GL resources, drawing to the offscreen buffer.
  mjv_defaultScene(&c.scene);
  mjv_makeScene(m, &c.scene, kMaxGeoms);
  mjv_defaultOption(&c.option);
  mjv_defaultCamera(&c.camera);
  c.camera.type = mjCAMERA_FIXED;
  c.camera.fixedcamid = mj_name2id(m, mjOBJ_CAMERA, "front");
  mjr_defaultContext(&c.render);
  mjr_makeContext(m, &c.render, mjFONTSCALE_100);
  mjr_setBuffer(mjFB_OFFSCREEN, &c.render);
  if (c.render.currentBuffer != mjFB_OFFSCREEN) {
    mjr_freeContext(&c.render);
    mjv_freeScene(&c.scene);
    OSMesaDestroyContext(c.gl);
    throw RenderError("MuJoCo: offscreen rendering is not supported by this GL context");
  }
  c.viewport = {0, 0, width, height};
}

Renderer::~Renderer() {
  Context& c = *context_;
  mjr_freeContext(&c.render);
  mjv_freeScene(&c.scene);
  OSMesaDestroyContext(c.gl);
}

Image Renderer::Render(BlockWorld& world, const std::string& overlay, const std::string& status) {
  Context& c = *context_;
  const WorldModel& model = world.world_model();
  OSMesaMakeCurrent(c.gl, c.gl_buffer.data(), GL_UNSIGNED_BYTE, c.viewport.width,
                    c.viewport.height);

  // Build the scene, then paint each block in its episode colour (the model is shared).
  mjv_updateScene(model.model(), world.data(), &c.option, nullptr, &c.camera, mjCAT_ALL,
                  &c.scene);
  const WorldState state = world.State();
  for (int g = 0; g < c.scene.ngeom; ++g) {
    mjvGeom& geom = c.scene.geoms[g];
    if (geom.objtype != mjOBJ_GEOM) continue;
    for (int slot = 0; slot < state.num_blocks; ++slot) {
      if (geom.objid != model.block_geom(slot)) continue;
      const float* rgba = kPaletteRgba[static_cast<int>(state.colors[slot])];
      for (int k = 0; k < 4; ++k) geom.rgba[k] = rgba[k];
    }
  }

  // The captions (the instruction, then the status), on a band below the scene that takes at
  // most a fifth of the frame, so that they never cover a block; the scene draws above it.
  const int line_height = c.render.charHeight + kLineGap;
  const std::vector<std::string> lines = CaptionLines(overlay, status, c.viewport.width - kTextMargin,
                                                      c.viewport.height / 5, line_height,
                                                      [&](unsigned char ch) { return ch < 127 ? c.render.charWidth[ch] : 0; });
  const int band = lines.empty() ? 0 : static_cast<int>(lines.size()) * line_height + kBandPadding;
  const mjrRect scene_rect = {0, band, c.viewport.width, c.viewport.height - band};
  const mjrRect band_rect = {0, 0, c.viewport.width, band};

  // Draw the scene, then the band and its text, and read back (GL rows run bottom-up: flip them).
  mjr_render(scene_rect, &c.scene, &c.render);
  if (band > 0) {
    mjr_rectangle(band_rect, 0.1f, 0.1f, 0.12f, 1);
    for (size_t i = 0; i < lines.size(); ++i) {
      // Each line centred on a strip of its own, the first at the top.
      const mjrRect strip = {0, band - kBandPadding / 2 - static_cast<int>(i + 1) * line_height, c.viewport.width,
                             line_height};
      mjr_label(strip, mjFONT_NORMAL, lines[i].c_str(), 0.1f, 0.1f, 0.12f, 1, 1, 1, 1, &c.render);
    }
  }
  Image image;
  image.width = c.viewport.width;
  image.height = c.viewport.height;
  std::vector<uint8_t> bottom_up(static_cast<size_t>(image.width) * image.height * 3);
  mjr_readPixels(bottom_up.data(), nullptr, c.viewport, &c.render);
  image.rgb.resize(bottom_up.size());
  const size_t row = static_cast<size_t>(image.width) * 3;
  for (int y = 0; y < image.height; ++y) {
    std::copy_n(bottom_up.data() + (image.height - 1 - y) * row, row, image.rgb.data() + y * row);
  }
  return image;
}

std::string EncodePng(const Image& image) {
  png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, nullptr, nullptr, nullptr);
  png_infop info = png != nullptr ? png_create_info_struct(png) : nullptr;
  if (info == nullptr) {
    png_destroy_write_struct(&png, nullptr);
    throw RenderError("libpng: out of memory");
  }
  // libpng reports errors by longjmp; nothing below owns resources beyond png/info and bytes.
  std::string bytes;
  if (setjmp(png_jmpbuf(png)) != 0) {
    png_destroy_write_struct(&png, &info);
    throw RenderError("libpng: encoding failed");
  }
  png_set_write_fn(
      png, &bytes,
      [](png_structp p, png_bytep data, png_size_t size) {
        static_cast<std::string*>(png_get_io_ptr(p))->append(reinterpret_cast<char*>(data), size);
      },
      nullptr);
  png_set_IHDR(png, info, image.width, image.height, 8, PNG_COLOR_TYPE_RGB, PNG_INTERLACE_NONE,
               PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
  png_write_info(png, info);
  for (int y = 0; y < image.height; ++y) {
    png_write_row(png, const_cast<png_bytep>(image.rgb.data() + static_cast<size_t>(y) * image.width * 3));
  }
  png_write_end(png, nullptr);
  png_destroy_write_struct(&png, &info);
  return bytes;
}

void WritePng(const std::string& path, const Image& image) {
  WriteFileAtomically(path, EncodePng(image));
}

std::string EncodeGif(const std::vector<Image>& frames, int delay_cs, int last_delay_cs) {
  if (frames.empty()) throw RenderError("GIF: no frames");
  const int width = frames[0].width, height = frames[0].height;
  std::string bytes;
  int error = 0;
  GifFileType* gif = EGifOpen(
      &bytes,
      [](GifFileType* file, const GifByteType* data, int size) {
        static_cast<std::string*>(file->UserData)->append(reinterpret_cast<const char*>(data), size);
        return size;
      },
      &error);
  if (gif == nullptr) throw RenderError(std::string("giflib: ") + GifErrorString(error));
  auto fail = [&](const char* what) {
    EGifCloseFile(gif, &error);
    throw RenderError(std::string("giflib: ") + what);
  };

  // Header and the Netscape extension that makes the animation loop.
  EGifSetGifVersion(gif, true);
  if (EGifPutScreenDesc(gif, width, height, 8, 0, nullptr) == GIF_ERROR) fail("screen descriptor");
  const unsigned char loop_forever[3] = {1, 0, 0};
  if (EGifPutExtensionLeader(gif, APPLICATION_EXT_FUNC_CODE) == GIF_ERROR ||
      EGifPutExtensionBlock(gif, 11, "NETSCAPE2.0") == GIF_ERROR ||
      EGifPutExtensionBlock(gif, 3, loop_forever) == GIF_ERROR || EGifPutExtensionTrailer(gif) == GIF_ERROR) {
    fail("loop extension");
  }

  // Each frame: quantized to its own palette, its delay, its rows.
  const size_t pixels = static_cast<size_t>(width) * height;
  std::vector<GifByteType> red(pixels), green(pixels), blue(pixels), indices(pixels);
  for (size_t f = 0; f < frames.size(); ++f) {
    const Image& frame = frames[f];
    if (frame.width != width || frame.height != height) fail("frames differ in size");
    for (size_t p = 0; p < pixels; ++p) {
      red[p] = frame.rgb[3 * p];
      green[p] = frame.rgb[3 * p + 1];
      blue[p] = frame.rgb[3 * p + 2];
    }
    int colours = 256;
    GifColorType palette[256];
    if (GifQuantizeBuffer(width, height, &colours, red.data(), green.data(), blue.data(), indices.data(), palette) ==
        GIF_ERROR) {
      fail("colour quantization");
    }
    GraphicsControlBlock control{DISPOSAL_UNSPECIFIED, false, f + 1 == frames.size() ? last_delay_cs : delay_cs,
                                 NO_TRANSPARENT_COLOR};
    GifByteType extension[4];
    EGifGCBToExtension(&control, extension);
    ColorMapObject* map = GifMakeMapObject(256, palette);
    const bool ok = map != nullptr && EGifPutExtension(gif, GRAPHICS_EXT_FUNC_CODE, 4, extension) != GIF_ERROR &&
                    EGifPutImageDesc(gif, 0, 0, width, height, false, map) != GIF_ERROR;
    GifFreeMapObject(map);
    if (!ok) fail("frame header");
    for (int y = 0; y < height; ++y) {
      if (EGifPutLine(gif, indices.data() + static_cast<size_t>(y) * width, width) == GIF_ERROR) fail("frame rows");
    }
  }
  if (EGifCloseFile(gif, &error) == GIF_ERROR) throw RenderError(std::string("giflib: ") + GifErrorString(error));
  return bytes;
}

void WriteGif(const std::string& path, const std::vector<Image>& frames, int delay_cs, int last_delay_cs) {
  WriteFileAtomically(path, EncodeGif(frames, delay_cs, last_delay_cs));
}

}  // namespace higher
