// reacqctl's commands run in-process (reacq::cli::Run) against an in-process server: the exact
// command shapes scripts depend on, their JSON, and their exit codes.
#include "client/cli/reacqctl.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <sstream>

#include "tests/server/test_util.h"

namespace reacq::cli {
namespace {

using ::testing::HasSubstr;
using json = nlohmann::json;

struct Result {
  int code = -1;
  std::string out;
  std::string err;
};

class ReacqctlTest : public ::testing::Test {
 protected:
  void SetUp() override {
    server_ = testing::TestServer::Start(testing::TestServerOptions(), &store_);
  }
  Result Ctl(std::vector<std::string> args) {
    args.insert(args.begin(), {"--server", server_->address});
    std::ostringstream out, err;
    Result r;
    r.code = cli::Run(args, out, err);
    r.out = out.str();
    r.err = err.str();
    return r;
  }
  static std::vector<json> JsonLines(const std::string& text) {
    std::vector<json> lines;
    std::istringstream in(text);
    std::string line;
    while (std::getline(in, line)) {
      if (!line.empty()) lines.push_back(json::parse(line));
    }
    return lines;
  }
  std::string TeachBox(const std::string& name = "box") {
    Result r = Ctl({"teach", "--image", testing::SamplePath("box.png"), "--polygon",
                    "4,4 319,4 319,218 4,218", "--name", name});
    EXPECT_EQ(r.code, kExitOk) << r.err;
    return r.out;
  }

  testing::RecordingStore store_;
  std::unique_ptr<testing::TestServer> server_;
  testing::TempDir dir_;
};

TEST(ParsePolygonArg, AcceptsPairsAndPlainLists) {
  std::vector<std::pair<double, double>> points;
  std::string error;
  ASSERT_TRUE(ParsePolygonArg("1,2 3.5,4 5,-6", &points, &error)) << error;
  ASSERT_EQ(points.size(), 3u);
  EXPECT_EQ(points[1], std::make_pair(3.5, 4.0));
  EXPECT_EQ(points[2], std::make_pair(5.0, -6.0));
  ASSERT_TRUE(ParsePolygonArg("200 160 600 160 600 480 200 480", &points, &error));
  EXPECT_EQ(points.size(), 4u);
  EXPECT_FALSE(ParsePolygonArg("1,2 3,4", &points, &error));
  EXPECT_THAT(error, HasSubstr("at least 3 points"));
  EXPECT_FALSE(ParsePolygonArg("1,2 3,4 5", &points, &error));
  EXPECT_THAT(error, HasSubstr("odd number"));
  EXPECT_FALSE(ParsePolygonArg("1,2 3,x 5,6", &points, &error));
  EXPECT_THAT(error, HasSubstr("'x' is not a number"));
}

TEST_F(ReacqctlTest, TeachDetectAndObjectCommands) {
  EXPECT_THAT(TeachBox(), HasSubstr("taught 'box' (object 1)"));

  // --json after the subcommand; one JSON object per image, streamed on one stream.
  const std::string scene = dir_.File("scene.png");
  cv::imwrite(scene, testing::WarpedBox(0.8, 10, 240, 180).image);
  const std::string annotated = dir_.File("annotated");
  Result detect = Ctl({"detect", "--camera", "front", scene, testing::SamplePath("box.png"),
                       "--json", "--annotate", annotated});
  ASSERT_EQ(detect.code, kExitOk) << detect.err;
  const std::vector<json> lines = JsonLines(detect.out);
  ASSERT_EQ(lines.size(), 2u);
  EXPECT_EQ(lines[0]["file"], scene);
  EXPECT_EQ(lines[0]["camera_id"], "front");
  EXPECT_EQ(lines[0]["sequence"], 1);
  EXPECT_EQ(lines[1]["sequence"], 2);
  ASSERT_EQ(lines[0]["detections"].size(), 1u);
  const json& d = lines[0]["detections"][0];
  EXPECT_EQ(d["name"], "box");
  EXPECT_EQ(d["id"], 1);
  EXPECT_GT(d["confidence"].get<double>(), 0.2);
  ASSERT_EQ(d["polygon"].size(), 4u);
  EXPECT_EQ(d["polygon"][0].size(), 2u);
  EXPECT_EQ(d["homography"].size(), 9u);
  const std::string png = lines[0]["annotated"];
  EXPECT_TRUE(std::filesystem::exists(png));
  EXPECT_EQ(cv::imread(png).cols, 480);

  // Human-readable: one line per image.
  Result human = Ctl({"detect", scene});
  ASSERT_EQ(human.code, kExitOk);
  EXPECT_THAT(human.out, HasSubstr(scene + ": box (id 1) confidence"));
  EXPECT_EQ(std::count(human.out.begin(), human.out.end(), '\n'), 1);

  // --json before the subcommand.
  Result list = Ctl({"--json", "list"});
  ASSERT_EQ(list.code, kExitOk);
  const json objects = json::parse(list.out);
  ASSERT_TRUE(objects.is_array());
  ASSERT_EQ(objects.size(), 1u);
  EXPECT_EQ(objects[0]["id"], 1);
  EXPECT_EQ(objects[0]["name"], "box");
  // The detects may have grown the model: the scene shows the box at 0.8 of its teach scale,
  // past the 1.2 scale step, and the frame gap counts the time since the teach too (issue 30).
  const int views = objects[0]["views"];
  EXPECT_GE(views, 1);
  EXPECT_LE(views, 2);
  EXPECT_EQ(objects[0]["last_seen"]["camera_id"], "default");

  Result get = Ctl({"get", "1", "--json"});
  ASSERT_EQ(get.code, kExitOk);
  EXPECT_EQ(json::parse(get.out)["view_list"].size(), static_cast<size_t>(views));

  Result query = Ctl({"query", "BOX"});
  ASSERT_EQ(query.code, kExitOk);
  EXPECT_THAT(query.out, HasSubstr("object 1 'box'"));
  EXPECT_THAT(query.out, HasSubstr("view 1: user gesture"));

  Result rename = Ctl({"rename", "1", "tire", "pallet"});
  ASSERT_EQ(rename.code, kExitOk);
  EXPECT_THAT(rename.out, HasSubstr("renamed object 1 to 'tire pallet'"));
  Result query_multiword = Ctl({"--json", "query", "tire", "pallet"});
  ASSERT_EQ(query_multiword.code, kExitOk);
  EXPECT_EQ(json::parse(query_multiword.out)["id"], 1);

  Result info = Ctl({"info", "--json"});
  ASSERT_EQ(info.code, kExitOk);
  const json i = json::parse(info.out);
  EXPECT_EQ(i["num_objects"], 1);
  EXPECT_EQ(i["api"], "reacq.v1");
  EXPECT_TRUE(i["engine_parameters"].contains("s_min"));
  EXPECT_THAT(Ctl({"info"}).out, HasSubstr("engine parameters:"));
  EXPECT_EQ(Ctl({"health"}).out, "SERVING\n");

  Result del = Ctl({"delete", "1"});
  ASSERT_EQ(del.code, kExitOk);
  EXPECT_THAT(del.out, HasSubstr("deleted object 1 'tire pallet'"));
  EXPECT_EQ(Ctl({"list"}).out, "no objects\n");
}

TEST_F(ReacqctlTest, FailedCallsExitNonZeroWithTheServersMessage) {
  TeachBox();
  Result duplicate = Ctl({"teach", "--image", testing::SamplePath("box.png"), "--polygon",
                          "4,4 319,4 319,218", "--name", "Box"});
  EXPECT_EQ(duplicate.code, kExitFailed);
  EXPECT_THAT(duplicate.err, HasSubstr("ALREADY_EXISTS: an object named 'box' already exists"));
  Result missing = Ctl({"query", "crate"});
  EXPECT_EQ(missing.code, kExitFailed);
  EXPECT_THAT(missing.err, HasSubstr("NOT_FOUND: no object named 'crate'; closest: 'box'"));
  Result outside = Ctl({"teach", "--image", testing::SamplePath("box.png"), "--polygon",
                        "4,4 900,4 900,218", "--name", "big"});
  EXPECT_EQ(outside.code, kExitFailed);
  EXPECT_THAT(outside.err, HasSubstr("INVALID_ARGUMENT: gesture: "));
  Result unreadable = Ctl(
      {"teach", "--image", dir_.File("nope.png"), "--polygon", "4,4 30,4 30,30", "--name", "x"});
  EXPECT_EQ(unreadable.code, kExitFailed);
  EXPECT_THAT(unreadable.err, HasSubstr("cannot read"));
  // A bad file ends the stream with the server's message, after the good ones were answered.
  const std::string junk = dir_.File("junk.png");
  std::ofstream(junk) << "not an image at all";
  Result stream = Ctl({"detect", testing::SamplePath("box.png"), junk});
  EXPECT_EQ(stream.code, kExitFailed);
  EXPECT_THAT(stream.out, HasSubstr("box.png: box (id 1)"));
  EXPECT_THAT(stream.err, HasSubstr("reacqctl: " + junk + ": INVALID_ARGUMENT: frame sequence 2"));

  // Unreachable server.
  std::ostringstream out, err;
  EXPECT_EQ(cli::Run({"--server", "127.0.0.1:1", "--timeout", "5", "list"}, out, err), kExitFailed);
  EXPECT_THAT(err.str(), HasSubstr("cannot reach reacq-server at 127.0.0.1:1"));
}

TEST_F(ReacqctlTest, UsageErrorsExitTwoAndHelpHelps) {
  EXPECT_EQ(Ctl({}).code, kExitUsage);
  EXPECT_EQ(Ctl({"frobnicate"}).code, kExitUsage);
  EXPECT_EQ(Ctl({"teach", "--image", "x.png", "--name", "x"}).code, kExitUsage);  // no polygon
  EXPECT_EQ(Ctl({"teach", "--polygon", "1,1 2,2 3,1", "--name", "x"}).code, kExitUsage);
  Result bad_polygon = Ctl({"teach", "--image", "x.png", "--polygon", "1,1 2,2", "--name", "x"});
  EXPECT_EQ(bad_polygon.code, kExitUsage);
  EXPECT_THAT(bad_polygon.err, HasSubstr("--polygon: a polygon needs at least 3 points"));
  EXPECT_EQ(Ctl({"get", "abc"}).code, kExitUsage);
  EXPECT_EQ(Ctl({"detect"}).code, kExitUsage);
  EXPECT_EQ(Ctl({"list", "--frob"}).code, kExitUsage);
  Result help = Ctl({"--help"});
  EXPECT_EQ(help.code, kExitOk);
  EXPECT_THAT(help.out, HasSubstr("teach --image FILE --polygon"));
  EXPECT_THAT(help.out, HasSubstr("detect [--camera ID]"));
  EXPECT_EQ(Ctl({"detect", "--help"}).code, kExitOk);
}

TEST_F(ReacqctlTest, TeachOnTheLatestStreamedFrame) {
  const std::string scene = dir_.File("scene.png");
  const testing::SyntheticFrame frame = testing::WarpedBox(0.8, 10, 240, 180);
  cv::imwrite(scene, frame.image);
  ASSERT_EQ(Ctl({"detect", "--camera", "tablet", scene}).code, kExitOk);
  std::string polygon;
  for (const cv::Point2d& p : frame.box_polygon) {
    polygon += std::to_string(p.x) + "," + std::to_string(p.y) + " ";
  }
  Result r = Ctl(
      {"--json", "teach", "--latest", "--camera", "tablet", "--polygon", polygon, "--name", "box"});
  ASSERT_EQ(r.code, kExitOk) << r.err;
  const json taught = json::parse(r.out);
  EXPECT_EQ(taught["name"], "box");
  EXPECT_EQ(taught["views"], 1);
  EXPECT_GT(taught["view_keypoints"].get<int>(), 50);
  EXPECT_EQ(taught["view_list"][0]["camera_id"], "tablet");
}

}  // namespace
}  // namespace reacq::cli
