#include "envs/render.h"

#include <gtest/gtest.h>

#include <gif_lib.h>

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <fstream>

namespace higher {
namespace {

TEST(Renderer, DrawsTheBlocksInTheirColours) {
  auto model = std::make_shared<const WorldModel>(EnvConfig{});
  BlockWorld world(model);
  WorldState state;
  state.num_blocks = 3;
  state.colors = {Color::kRed, Color::kBlue, Color::kGreen};
  state.positions[0] = {0, 0};
  state.positions[1] = {-0.25, 0.2};
  state.positions[2] = {0.25, 0.2};
  state.pusher = {0, -0.3};
  world.SetState(state);

  // At the GIFs' size: on a smaller frame the wrapped instruction covers the far blocks.
  Renderer renderer(*model, 320, 240);
  const Image image = renderer.Render(world, "push the red block left of the blue block");
  ASSERT_EQ(image.rgb.size(), 320u * 240u * 3u);
  // Count strongly red, blue and green pixels: each block shows up.
  int red = 0, blue = 0, green = 0;
  for (size_t i = 0; i < image.rgb.size(); i += 3) {
    const int r = image.rgb[i], g = image.rgb[i + 1], b = image.rgb[i + 2];
    red += r > 120 && g < 70 && b < 70;
    green += g > 100 && r < 70 && b < 90;
    blue += b > 120 && r < 70 && g < 110;
  }
  EXPECT_GT(red, 10);
  EXPECT_GT(blue, 10);
  EXPECT_GT(green, 10);
  // The red block at the centre of the table appears near the centre of the scene, which the
  // caption band below it shifts up.
  bool red_near_centre = false;
  for (int y = 90; y <= 120; ++y) red_near_centre = red_near_centre || image.rgb[(y * 320 + 160) * 3] > 100;
  EXPECT_TRUE(red_near_centre);
}

// Pixels of a block's palette colour in rows [from, to) of an image.
int BlockPixels(const Image& image, int from, int to) {
  int count = 0;
  for (int y = from; y < to; ++y) {
    for (int x = 0; x < image.width; ++x) {
      const uint8_t* p = &image.rgb[(static_cast<size_t>(y) * image.width + x) * 3];
      count += (p[0] > 120 && p[1] < 70 && p[2] < 70) || (p[1] > 100 && p[0] < 70 && p[2] < 90) ||
               (p[2] > 120 && p[0] < 70 && p[1] < 110);
    }
  }
  return count;
}

// The captions stay on a band below the scene, at most a fifth of the frame (#36: at 320x240 the
// step caption covered 40% of the frame and hid a block): other captions change only rows in the
// bottom fifth, no block is drawn there, and a caption longer than the frame is wrapped, not cut
// at its edge (#21: "step 6: push the red bloc").
TEST(Renderer, CaptionsStayOnABandBelowTheScene) {
  auto model = std::make_shared<const WorldModel>(EnvConfig{});
  BlockWorld world(model);
  std::vector<float> observation(world.observation_size());
  world.Reset(1, observation.data());
  Renderer renderer(*model, 320, 240);
  const Image a = renderer.Render(world, "push the red block left of the blue block", "step 1: push the red block left");
  const Image b = renderer.Render(world, "move the green cube into the back-left corner of the table, please",
                                  "step 6: push the blue block right, towards the green one and past it");
  WritePng(testing::TempDir() + "/caption.png", b);
  int top_changed = 240, right_most = -1;
  for (int y = 0; y < 240; ++y) {
    for (int x = 0; x < 320; ++x) {
      const size_t i = (static_cast<size_t>(y) * 320 + x) * 3;
      if (std::memcmp(&a.rgb[i], &b.rgb[i], 3) == 0) continue;
      top_changed = std::min(top_changed, y);
      right_most = std::max(right_most, x);
    }
  }
  EXPECT_GE(top_changed, 240 - 240 / 5) << "a caption reaches above the bottom fifth";
  EXPECT_LT(right_most, 316) << "the caption reaches the frame's edge";
  EXPECT_GT(right_most, 150);
  EXPECT_EQ(BlockPixels(b, 240 - 240 / 5, 240), 0) << "a block is drawn under the captions";
  EXPECT_GT(BlockPixels(b, 0, 240 - 240 / 5), 30);
}

TEST(Renderer, CaptionLinesFitTheirBandOrAreLeftOut) {
  auto width_of = [](unsigned char) { return 7; };
  // 10 characters a line; both texts fit in 3 lines of 14 pixels.
  EXPECT_EQ(CaptionLines("push the red", "step 1", 70, 50, 14, width_of),
            (std::vector<std::string>{"push the", "red", "step 1"}));
  // Two lines fit: the instruction keeps one, cut short with "...", and the status the other.
  EXPECT_EQ(CaptionLines("push the red", "step 1", 70, 36, 14, width_of),
            (std::vector<std::string>{"push th...", "step 1"}));
  EXPECT_EQ(CaptionLines("push the red", "", 70, 36, 14, width_of), (std::vector<std::string>{"push the", "red"}));
  // One line fits: the instruction's.
  EXPECT_EQ(CaptionLines("push the red", "step 1", 70, 24, 14, width_of), (std::vector<std::string>{"push th..."}));
  // No line fits: no captions.
  EXPECT_TRUE(CaptionLines("push the red", "step 1", 70, 12, 14, width_of).empty());
  EXPECT_TRUE(CaptionLines("", "", 70, 50, 14, width_of).empty());
}

TEST(Renderer, RejectsSizesBeyondTheOffscreenBuffer) {
  auto model = std::make_shared<const WorldModel>(EnvConfig{});
  EXPECT_THROW(Renderer(*model, 5000, 100), RenderError);
}

TEST(WritePng, WritesAValidPngAtomically) {
  Image image;
  image.width = 4;
  image.height = 3;
  image.rgb.assign(4 * 3 * 3, 200);
  const std::string dir = testing::TempDir() + "/png_test";
  std::filesystem::create_directories(dir);
  const std::string path = dir + "/out.png";
  WritePng(path, image);
  std::ifstream in(path, std::ios::binary);
  char signature[8];
  in.read(signature, 8);
  EXPECT_EQ(std::string(signature, 8), "\x89PNG\r\n\x1a\n");
  for (const auto& entry : std::filesystem::directory_iterator(dir)) {
    EXPECT_EQ(entry.path().filename(), "out.png");  // no temporary left behind
  }
  EXPECT_THROW(WritePng(dir + "/no/such/dir/out.png", image), FileError);
}

// A GIF a viewer can read: decoded by giflib, it has every frame, the size, the delays and
// colours close to the frames'.
TEST(Gif, RoundTripsThroughGiflib) {
  std::vector<Image> frames(3);
  for (int f = 0; f < 3; ++f) {
    frames[f].width = 40;
    frames[f].height = 30;
    frames[f].rgb.assign(40 * 30 * 3, 0);
    for (int p = 0; p < 40 * 30; ++p) frames[f].rgb[3 * p + f] = 200;  // frame f: pure red, green or blue
  }
  const std::string bytes = EncodeGif(frames, 8, 150);
  struct Reader {
    const std::string* bytes;
    size_t offset;
  } reader{&bytes, 0};
  int error = 0;
  GifFileType* gif = DGifOpen(
      &reader,
      [](GifFileType* file, GifByteType* out, int size) {
        auto* r = static_cast<Reader*>(file->UserData);
        const int n = static_cast<int>(std::min<size_t>(size, r->bytes->size() - r->offset));
        std::memcpy(out, r->bytes->data() + r->offset, n);
        r->offset += n;
        return n;
      },
      &error);
  ASSERT_NE(gif, nullptr);
  ASSERT_EQ(DGifSlurp(gif), GIF_OK);
  EXPECT_EQ(gif->SWidth, 40);
  EXPECT_EQ(gif->SHeight, 30);
  ASSERT_EQ(gif->ImageCount, 3);
  for (int f = 0; f < 3; ++f) {
    const SavedImage& image = gif->SavedImages[f];
    GraphicsControlBlock control;
    ASSERT_EQ(DGifSavedExtensionToGCB(gif, f, &control), GIF_OK);
    EXPECT_EQ(control.DelayTime, f == 2 ? 150 : 8);
    const GifColorType colour = image.ImageDesc.ColorMap->Colors[image.RasterBits[0]];
    const int channels[3] = {colour.Red, colour.Green, colour.Blue};
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(channels[c], c == f ? 200 : 0, 8) << "frame " << f << " channel " << c;
  }
  DGifCloseFile(gif, &error);
  EXPECT_THROW(EncodeGif({}, 8, 8), RenderError);
}

}  // namespace
}  // namespace higher
