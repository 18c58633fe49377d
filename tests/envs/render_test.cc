#include "envs/render.h"

#include <gtest/gtest.h>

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

  Renderer renderer(*model, 160, 120);
  const Image image = renderer.Render(world, "push the red block left of the blue block");
  ASSERT_EQ(image.rgb.size(), 160u * 120u * 3u);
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
  // The red block at the centre of the table appears near the image centre.
  const size_t centre = (60 * 160 + 80) * 3;
  EXPECT_GT(image.rgb[centre], 100);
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

}  // namespace
}  // namespace higher
