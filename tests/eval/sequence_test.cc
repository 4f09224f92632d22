#include "tests/eval/sequence.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "tests/eval/eval_test_util.h"

namespace reacq::eval {
namespace {

using ::testing::HasSubstr;
using testing::TempDir;
using testing::WriteSequence;
using testing::WriteText;

std::vector<cv::Rect> FourBoxes() {
  return {{40, 30, 80, 60}, {44, 30, 80, 60}, {0, 0, 0, 0}, {52, 34, 90, 66}};
}

TEST(NominalTimestampTest, ThirtyFramesASecondFromFrameOne) {
  EXPECT_EQ(NominalTimestampNs(1), 0);
  EXPECT_EQ(NominalTimestampNs(2), 33'333'333);
  EXPECT_EQ(NominalTimestampNs(31), 1'000'000'000);
  EXPECT_EQ(NominalTimestampNs(1741), 58'000'000'000);
}

TEST(LoadSequenceTest, LoadsFramesTruthAndTeach) {
  TempDir tmp;
  const std::string dir = tmp.path() + "/toy";
  WriteSequence(dir, FourBoxes());
  auto seq = LoadSequence(dir + "/");
  ASSERT_TRUE(seq.ok()) << seq.status().ToString();
  EXPECT_EQ(seq->name, "toy");
  EXPECT_EQ(seq->num_frames(), 4);
  EXPECT_EQ(seq->teach_frame, 1);
  ASSERT_EQ(seq->teach_polygon.size(), 4u);
  EXPECT_DOUBLE_EQ(seq->teach_box().w, 80);
  ASSERT_TRUE(seq->truth[1].has_value());
  EXPECT_DOUBLE_EQ(seq->truth[1]->x, 44);
  EXPECT_FALSE(seq->truth[2].has_value());
  EXPECT_TRUE(seq->truth_polygons.empty());
  auto image = ReadFrame(*seq, 4);
  ASSERT_TRUE(image.ok());
  EXPECT_EQ(image->cols, 320);
  EXPECT_EQ(image->channels(), 3);
}

TEST(LoadSequenceTest, MissingFolderIsNamed) {
  auto seq = LoadSequence("/nonexistent/reacq/seq");
  EXPECT_EQ(seq.status().code(), StatusCode::kNotFound);
  EXPECT_THAT(seq.status().message(), HasSubstr("/nonexistent/reacq/seq does not exist"));
}

TEST(LoadSequenceTest, MissingFilesAreNamed) {
  TempDir tmp;
  const std::string dir = tmp.path() + "/toy";
  WriteSequence(dir, FourBoxes());
  std::filesystem::remove(dir + "/teach.txt");
  auto seq = LoadSequence(dir);
  EXPECT_EQ(seq.status().code(), StatusCode::kNotFound);
  EXPECT_THAT(seq.status().message(), HasSubstr(dir + "/teach.txt does not exist"));
  std::filesystem::remove_all(dir + "/frames");
  EXPECT_THAT(LoadSequence(dir).status().message(), HasSubstr("has no frames folder"));
}

TEST(LoadSequenceTest, TooFewGroundTruthLinesNameTheFileAndTheMissingLine) {
  TempDir tmp;
  const std::string dir = tmp.path() + "/toy";
  WriteSequence(dir, FourBoxes());
  WriteText(dir + "/groundtruth.txt", "40,30,80,60\n44,30,80,60\nnan,nan,nan,nan\n");
  auto seq = LoadSequence(dir);
  EXPECT_EQ(seq.status().code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(seq.status().message(), HasSubstr(dir + "/groundtruth.txt: 3 lines for 4 frames"));
  EXPECT_THAT(seq.status().message(), HasSubstr("line 4 (frame 4) is missing"));
}

TEST(LoadSequenceTest, TooManyGroundTruthLinesNameTheExtraLine) {
  TempDir tmp;
  const std::string dir = tmp.path() + "/toy";
  WriteSequence(dir, FourBoxes());
  WriteText(dir + "/groundtruth.txt", "1,1,5,5\n1,1,5,5\n1,1,5,5\n1,1,5,5\n1,1,5,5\n\n");
  auto seq = LoadSequence(dir);
  EXPECT_THAT(seq.status().message(), HasSubstr("groundtruth.txt: 5 lines for 4 frames"));
  EXPECT_THAT(seq.status().message(), HasSubstr("line 5 has no frame"));
  EXPECT_THAT(seq.status().message(), HasSubstr("000005.jpg does not exist"));
}

TEST(LoadSequenceTest, MalformedGroundTruthLinesNameFileAndLine) {
  TempDir tmp;
  const std::string dir = tmp.path() + "/toy";
  WriteSequence(dir, FourBoxes());
  WriteText(dir + "/groundtruth.txt", "40,30,80,60\n44,30,eighty,60\nnan,nan,nan,nan\n1,1,5,5\n");
  EXPECT_THAT(LoadSequence(dir).status().message(),
              HasSubstr(dir + "/groundtruth.txt:2: 'eighty' is not a number"));
  WriteText(dir + "/groundtruth.txt", "40,30,80,60\n44,30,80\nnan,nan,nan,nan\n1,1,5,5\n");
  EXPECT_THAT(LoadSequence(dir).status().message(),
              HasSubstr("groundtruth.txt:2: expected x,y,w,h"));
  WriteText(dir + "/groundtruth.txt", "40,30,80,60\n44,30,80,60\nnan,nan,nan,nan\n1,1,0,5\n");
  EXPECT_THAT(LoadSequence(dir).status().message(),
              HasSubstr("groundtruth.txt:4: box '1,1,0,5' has a width or height <= 0"));
}

TEST(LoadSequenceTest, AGapInTheFramesNamesTheMissingFrame) {
  TempDir tmp;
  const std::string dir = tmp.path() + "/toy";
  WriteSequence(dir, FourBoxes());
  std::filesystem::remove(dir + "/frames/000002.jpg");
  auto seq = LoadSequence(dir);
  EXPECT_EQ(seq.status().code(), StatusCode::kNotFound);
  EXPECT_THAT(seq.status().message(), HasSubstr(dir + "/frames/000002.jpg is missing"));
}

TEST(LoadSequenceTest, AnUnreadableFrameIsNamedWhenRead) {
  TempDir tmp;
  const std::string dir = tmp.path() + "/toy";
  WriteSequence(dir, FourBoxes());
  WriteText(dir + "/frames/000003.jpg", "this is not a JPEG");
  auto seq = LoadSequence(dir);
  ASSERT_TRUE(seq.ok()) << seq.status().ToString();
  auto image = ReadFrame(*seq, 3);
  EXPECT_EQ(image.status().code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(image.status().message(),
              HasSubstr("cannot decode frame " + dir + "/frames/000003.jpg"));
}

TEST(LoadSequenceTest, BadTeachLinesAreNamed) {
  TempDir tmp;
  const std::string dir = tmp.path() + "/toy";
  WriteSequence(dir, FourBoxes());
  WriteText(dir + "/teach.txt", "1 10 10 20 10\n");
  EXPECT_THAT(LoadSequence(dir).status().message(),
              HasSubstr("teach.txt:1: the gesture has 2 points; it needs at least 3"));
  WriteText(dir + "/teach.txt", "9 10 10 20 10 20 20\n");
  EXPECT_THAT(LoadSequence(dir).status().message(),
              HasSubstr("teach.txt:1: teach frame 9 is outside the sequence's frames 1..4"));
  WriteText(dir + "/teach.txt", "1 10 10 20 10 20\n");
  EXPECT_THAT(LoadSequence(dir).status().message(), HasSubstr("teach.txt:1: odd number"));
  WriteText(dir + "/teach.txt", "first 10 10 20 10 20 20\n");
  EXPECT_THAT(LoadSequence(dir).status().message(), HasSubstr("teach.txt:1: expected 'FRAME"));
  WriteText(dir + "/teach.txt", "");
  EXPECT_THAT(LoadSequence(dir).status().message(), HasSubstr("teach.txt: empty"));
}

TEST(LoadSequenceTest, PolygonFileIsCheckedLikeTheBoxes) {
  TempDir tmp;
  const std::string dir = tmp.path() + "/toy";
  WriteSequence(dir, FourBoxes());
  WriteText(dir + "/groundtruth_polygon.txt", "1 1 5 1 5 5\nnan\n1 1 5 1 5 5\n");
  EXPECT_THAT(LoadSequence(dir).status().message(),
              HasSubstr("groundtruth_polygon.txt: 3 lines for 4 frames"));
  WriteText(dir + "/groundtruth_polygon.txt", "1 1 5 1 5 5\nnan\n1 1 5 1 5 5\n1 1 2 2 3 3\n");
  auto seq = LoadSequence(dir);
  ASSERT_TRUE(seq.ok()) << seq.status().ToString();
  ASSERT_EQ(seq->truth_polygons.size(), 4u);
  EXPECT_TRUE(seq->truth_polygons[1].empty());
  EXPECT_EQ(seq->truth_polygons[3].size(), 3u);
}

TEST(EvaluatedFramesTest, StrideAndMaxFrames) {
  Sequence seq;
  seq.frame_paths.resize(25);
  seq.teach_frame = 1;
  EXPECT_EQ(EvaluatedFrames(seq, 1, 0).size(), 24u);
  EXPECT_EQ(EvaluatedFrames(seq, 10, 0), (std::vector<int>{11, 21}));
  EXPECT_EQ(EvaluatedFrames(seq, 1, 5), (std::vector<int>{2, 3, 4, 5}));
  EXPECT_EQ(EvaluatedFrames(seq, 10, 20), (std::vector<int>{11}));
  seq.teach_frame = 3;
  EXPECT_EQ(EvaluatedFrames(seq, 10, 0), (std::vector<int>{13, 23}));
  seq.frame_paths.resize(6);
  seq.teach_frame = 1;
  EXPECT_TRUE(EvaluatedFrames(seq, 10, 0).empty());  // the Oxford sets at stride 10
}

TEST(ExpandSequenceDirsTest, AFolderOfSequencesStandsForAllOfThem) {
  TempDir tmp;
  WriteSequence(tmp.path() + "/b_seq", FourBoxes());
  WriteSequence(tmp.path() + "/a_seq", FourBoxes());
  std::filesystem::create_directories(tmp.path() + "/not_a_sequence");
  auto dirs = ExpandSequenceDirs({tmp.path()});
  ASSERT_TRUE(dirs.ok()) << dirs.status().ToString();
  ASSERT_EQ(dirs->size(), 2u);
  EXPECT_THAT((*dirs)[0], HasSubstr("a_seq"));
  EXPECT_THAT((*dirs)[1], HasSubstr("b_seq"));
  auto one = ExpandSequenceDirs({tmp.path() + "/b_seq"});
  ASSERT_TRUE(one.ok());
  EXPECT_EQ(one->size(), 1u);
  EXPECT_EQ(ExpandSequenceDirs({tmp.path() + "/missing"}).status().code(), StatusCode::kNotFound);
  EXPECT_THAT(ExpandSequenceDirs({tmp.path() + "/not_a_sequence"}).status().message(),
              HasSubstr("is neither a sequence"));
}

// ---- the robustness protocols ---------------------------------------------------------------

// 12 frames, the box moving 4 px right per frame, absent on frame 5.
Sequence TwelveFrames(TempDir* tmp) {
  std::vector<cv::Rect> boxes;
  for (int i = 0; i < 12; ++i) boxes.push_back(i == 4 ? cv::Rect() : cv::Rect(20 + 4 * i, 30, 80, 60));
  const std::string dir = tmp->path() + "/toy";
  WriteSequence(dir, boxes);
  auto seq = LoadSequence(dir);
  EXPECT_TRUE(seq.ok()) << seq.status().ToString();
  return seq.ok() ? *seq : Sequence();
}

const Sequence* Variant(const std::vector<Sequence>& variants, const std::string& tag) {
  for (const Sequence& v : variants) {
    if (v.variant == tag) return &v;
  }
  return nullptr;
}

TEST(ScaledSequenceTest, FramesTruthAndTeachAreResizedTogether) {
  TempDir tmp;
  const std::string dir = tmp.path() + "/toy";
  WriteSequence(dir, FourBoxes());
  auto seq = LoadSequence(dir);
  ASSERT_TRUE(seq.ok()) << seq.status().ToString();
  const Sequence half = ScaledSequence(*seq, 0.5);
  EXPECT_EQ(half.name, "toy@x0.5");
  EXPECT_EQ(half.base, "toy@x0.5");
  EXPECT_EQ(half.variant, "");
  auto frame = ReadFrame(half, 2);
  ASSERT_TRUE(frame.ok()) << frame.status().ToString();
  EXPECT_EQ(frame->size(), cv::Size(160, 120));
  EXPECT_EQ(ReadFrame(*seq, 2)->size(), cv::Size(320, 240));  // the loaded one is unchanged
  ASSERT_TRUE(half.truth[1].has_value());
  EXPECT_DOUBLE_EQ(half.truth[1]->x, 22);
  EXPECT_DOUBLE_EQ(half.truth[1]->w, 40);
  EXPECT_FALSE(half.truth[2].has_value());
  EXPECT_DOUBLE_EQ(half.teach_box().w, 40);
  EXPECT_DOUBLE_EQ(half.teach_box().h, 30);
  // Its protocol variants keep the scale and are named after it.
  const std::vector<Sequence> variants = ProtocolVariants(half, 1, true, false, cv::Size());
  ASSERT_GE(variants.size(), 2u);
  EXPECT_EQ(variants[1].name, "toy@x0.5~b1");
  EXPECT_EQ(ReadFrame(variants[1], 1)->size(), cv::Size(160, 120));
}

TEST(ProtocolVariantsTest, WithoutProtocolsTheSequenceIsItsOwnOnlyVariant) {
  TempDir tmp;
  const Sequence seq = TwelveFrames(&tmp);
  const std::vector<Sequence> v = ProtocolVariants(seq, 1, false, false, {});
  ASSERT_EQ(v.size(), 1u);
  EXPECT_EQ(v[0].name, "toy");
  EXPECT_EQ(v[0].base, "toy");
  EXPECT_EQ(v[0].variant, "");
  EXPECT_EQ(v[0].frame_paths, seq.frame_paths);
}

TEST(ProtocolVariantsTest, TreStartsAreSpreadAndTaughtFromTheTruthThere) {
  TempDir tmp;
  const Sequence seq = TwelveFrames(&tmp);
  const std::vector<Sequence> v = ProtocolVariants(seq, 3, false, false, {});
  ASSERT_EQ(v.size(), 3u);
  // Start 2 at frame round(12/3)+1 = 5, absent there: frame 6. Start 3 at frame 9.
  const Sequence* f2 = Variant(v, "f2");
  ASSERT_NE(f2, nullptr);
  EXPECT_EQ(f2->name, "toy~f2");
  EXPECT_EQ(f2->base, "toy");
  ASSERT_FALSE(f2->source_frames.empty());
  EXPECT_EQ(f2->source_frames.front(), 6);
  EXPECT_EQ(f2->source_frames.back(), 12);
  EXPECT_EQ(f2->num_frames(), 7);
  EXPECT_EQ(f2->frame_paths[0], seq.frame_paths[5]);
  EXPECT_EQ(f2->teach_frame, 1);
  EXPECT_DOUBLE_EQ(f2->teach_box().x, 20 + 4 * 5);
  EXPECT_DOUBLE_EQ(f2->teach_box().w, 80);
  ASSERT_TRUE(f2->truth[1].has_value());
  EXPECT_DOUBLE_EQ(f2->truth[1]->x, 20 + 4 * 6);
  const Sequence* f3 = Variant(v, "f3");
  ASSERT_NE(f3, nullptr);
  EXPECT_EQ(f3->source_frames.front(), 9);
}

TEST(ProtocolVariantsTest, ReversePlaysBackwardFromTheLastFrameWithTruth) {
  TempDir tmp;
  const Sequence seq = TwelveFrames(&tmp);
  const std::vector<Sequence> v = ProtocolVariants(seq, 3, true, false, {});
  const Sequence* b1 = Variant(v, "b1");
  const Sequence* b2 = Variant(v, "b2");
  const Sequence* b3 = Variant(v, "b3");
  ASSERT_NE(b1, nullptr);
  ASSERT_NE(b2, nullptr);
  ASSERT_NE(b3, nullptr);
  EXPECT_EQ(b1->source_frames, (std::vector<int>{12, 11, 10, 9, 8, 7, 6, 5, 4, 3, 2, 1}));
  EXPECT_DOUBLE_EQ(b1->teach_box().x, 20 + 4 * 11);
  EXPECT_FALSE(b1->truth[7].has_value());  // frame 5
  EXPECT_EQ(b2->source_frames.front(), 8);
  EXPECT_EQ(b3->source_frames.front(), 4);
  EXPECT_EQ(b3->source_frames.back(), 1);
}

TEST(ProtocolVariantsTest, SreShiftsAndScalesTheTeachGestureWithinTheFrame) {
  TempDir tmp;
  Sequence seq = TwelveFrames(&tmp);
  const Box teach = seq.teach_box();  // 20, 30, 80 x 60
  const std::vector<Sequence> v = ProtocolVariants(seq, 1, false, true, cv::Size(320, 240));
  ASSERT_EQ(v.size(), 7u);
  auto box = [&](const std::string& tag) { return Variant(v, tag)->teach_box(); };
  EXPECT_DOUBLE_EQ(box("sre-l").x, teach.x - 8);
  EXPECT_DOUBLE_EQ(box("sre-r").x, teach.x + 8);
  EXPECT_DOUBLE_EQ(box("sre-u").y, teach.y - 6);
  EXPECT_DOUBLE_EQ(box("sre-d").y, teach.y + 6);
  EXPECT_DOUBLE_EQ(box("sre-0.9").w, teach.w * 0.9);
  EXPECT_DOUBLE_EQ(box("sre-1.1").h, teach.h * 1.1);
  EXPECT_NEAR(box("sre-1.1").centre_x(), teach.centre_x(), 1e-9);
  EXPECT_EQ(Variant(v, "sre-l")->frame_paths, seq.frame_paths);
  // Clipped to the frame: a gesture at the left edge shifted left stays inside.
  for (Point& p : seq.teach_polygon) p.x -= 20;
  const std::vector<Sequence> edge = ProtocolVariants(seq, 1, false, true, cv::Size(320, 240));
  EXPECT_DOUBLE_EQ(Variant(edge, "sre-l")->teach_box().x, 0);
}

}  // namespace
}  // namespace reacq::eval
