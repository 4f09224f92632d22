// Unit tests of reacq-stream's frame sources and pose table (client/stream/source.h), on small
// files made in a temporary directory.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>

#include "client/stream/source.h"

namespace reacq::stream {
namespace {

namespace fs = std::filesystem;

class StreamSourceTest : public ::testing::Test {
 protected:
  void SetUp() override {
    char tmpl[] = "/tmp/reacq-source-test.XXXXXX";
    ASSERT_NE(mkdtemp(tmpl), nullptr);
    dir_ = tmpl;
  }
  void TearDown() override { fs::remove_all(dir_); }

  void WriteImage(const std::string& name, int value) {
    cv::Mat image(24, 32, CV_8UC3, cv::Scalar(value, value, value));
    ASSERT_TRUE(cv::imwrite((fs::path(dir_) / name).string(), image));
  }
  std::string WriteText(const std::string& name, const std::string& text) {
    const std::string path = (fs::path(dir_) / name).string();
    std::ofstream(path) << text;
    return path;
  }

  std::string dir_;
};

TEST_F(StreamSourceTest, FolderIsReadInNameOrderAndRewinds) {
  WriteImage("000002.png", 20);
  WriteImage("000001.png", 10);
  WriteImage("000003.png", 30);
  WriteText("notes.txt", "not an image");
  auto source = OpenSource(dir_, 2.0);
  ASSERT_TRUE(source.ok()) << source.status().ToString();
  EXPECT_FALSE((*source)->live());
  SourceFrame frame;
  std::vector<int> values;
  while ((*source)->Read(&frame)) values.push_back(frame.image.at<cv::Vec3b>(0, 0)[0]);
  EXPECT_EQ(values, (std::vector<int>{10, 20, 30}));
  EXPECT_EQ(frame.number, 3);
  EXPECT_EQ(frame.name, "000003.png");
  EXPECT_DOUBLE_EQ(frame.media_time_s, 1.0);  // (3 - 1) / 2 fps
  ASSERT_TRUE((*source)->Rewind());
  ASSERT_TRUE((*source)->Read(&frame));
  EXPECT_EQ(frame.number, 1);
}

TEST_F(StreamSourceTest, GlobSelectsMatchingImages) {
  WriteImage("a1.png", 1);
  WriteImage("a2.png", 2);
  WriteImage("b1.png", 3);
  auto source = OpenSource(dir_ + "/a*.png", 0);
  ASSERT_TRUE(source.ok());
  SourceFrame frame;
  int n = 0;
  while ((*source)->Read(&frame)) ++n;
  EXPECT_EQ(n, 2);
}

TEST_F(StreamSourceTest, MissingSourcesAreNotFound) {
  EXPECT_EQ(OpenSource(dir_ + "/nothing.mp4", 0).status().code(), StatusCode::kNotFound);
  EXPECT_EQ(OpenSource(dir_ + "/*.jpg", 0).status().code(), StatusCode::kNotFound);
  EXPECT_EQ(OpenSource(dir_, 0).status().code(), StatusCode::kNotFound);  // no images in it
  EXPECT_EQ(OpenSource("/dev/video99", 0).status().code(), StatusCode::kNotFound);
  const std::string junk = WriteText("junk.mp4", "this is not a video");
  EXPECT_EQ(OpenSource(junk, 0).status().code(), StatusCode::kInvalidArgument);
}

TEST_F(StreamSourceTest, PosesByTimeAreTheNearestWithinTheGap) {
  const std::string path = WriteText("poses.csv",
                                     "timestamp,x,y,z,roll,pitch,yaw\n"
                                     "0.0,1,0,0,0,0,0\n"
                                     "1.0 2 0 0 0 0 0.5\n"
                                     "2.0,3,0,0,0,0,1.0\n");
  auto table = PoseTable::Load(path);
  ASSERT_TRUE(table.ok()) << table.status().ToString();
  EXPECT_EQ(table->size(), 3u);
  EXPECT_FALSE(table->by_frame());
  SourceFrame frame;
  frame.media_time_s = 1.2;
  auto pose = table->Lookup(frame, 0, 0.5);
  ASSERT_TRUE(pose.has_value());
  EXPECT_DOUBLE_EQ(pose->x_m, 2.0);
  EXPECT_DOUBLE_EQ(pose->yaw_rad, 0.5);
  frame.media_time_s = 3.0;  // 1 s after the last row
  EXPECT_FALSE(table->Lookup(frame, 0, 0.5).has_value());
}

TEST_F(StreamSourceTest, PosesByFrameNumberMatchExactly) {
  const std::string path =
      WriteText("poses.csv", "frame,x,y,z,roll,pitch,yaw\n11,1,2,3,0,0,0\n21,4,5,6,0,0,0\n");
  auto table = PoseTable::Load(path);
  ASSERT_TRUE(table.ok());
  EXPECT_TRUE(table->by_frame());
  SourceFrame frame;
  frame.number = 21;
  auto pose = table->Lookup(frame, 0, 0.5);
  ASSERT_TRUE(pose.has_value());
  EXPECT_DOUBLE_EQ(pose->z_m, 6.0);
  frame.number = 20;
  EXPECT_FALSE(table->Lookup(frame, 0, 0.5).has_value());
}

TEST_F(StreamSourceTest, MalformedPoseFilesSayWhereAndWhat) {
  auto table = PoseTable::Load(WriteText("bad.csv", "t,x,y,z,roll,pitch,yaw\n0,1,2,3\n"));
  ASSERT_FALSE(table.ok());
  EXPECT_EQ(table.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(table.status().message().find("bad.csv:2"), std::string::npos)
      << table.status().message();
  EXPECT_EQ(PoseTable::Load(dir_ + "/none.csv").status().code(), StatusCode::kNotFound);
  table = PoseTable::Load(WriteText("text.csv", "root:x:0:0:root:/root:/bin/bash\nbin:x:1:1\n"));
  ASSERT_FALSE(table.ok());
  EXPECT_NE(table.status().message().find(":2"), std::string::npos) << table.status().message();
}

}  // namespace
}  // namespace reacq::stream
