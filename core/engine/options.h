// Every parameter of the engine, as one composed options struct with named presets, validated
// once (Check names the field and the bad value), and settable by name so that the server's
// configuration file and the tools' flags share one table.
#pragma once

#include <string>
#include <vector>

#include "core/augmentation/augmentation.h"
#include "core/common/status.h"
#include "core/features/features.h"
#include "core/geometry/homography.h"
#include "core/matching/index.h"
#include "core/matching/matcher.h"
#include "core/reasoning/reasoning.h"
#include "core/tracking/track.h"

namespace reacq {

struct EngineOptions {
  FeatureOptions features;
  MatchOptions matching;
  RansacOptions ransac;
  ConfidenceOptions confidence;
  ReasoningOptions reasoning;
  AugmentationOptions augmentation;
  // A gesture must hold at least this many keypoints to become a model.
  int min_model_keypoints = 12;
  // RANSAC runs only on views with at least this many correspondences (>= 4).
  int min_correspondences = 8;
  // A hypothesis is verified only with at least this many RANSAC inliers (0 = no bar beyond
  // t_c): a homography has 4 points of freedom, and a small view reaches t_c with 5 inliers,
  // which a crowded database gives by chance (issue 11's cross-detections).
  int min_inliers = 8;
  // ... and at least this many of them at distinct locations, both in the view and in the frame
  // (within 1 px; 0 = no bar). A homography through 4 frame keypoints fits any 4 view keypoints
  // exactly, and SIFT's repeated keypoints (one per orientation) and many view keypoints sharing
  // one frame keypoint as nearest neighbour can make 8-21 inliers of 4-6 locations: the chance
  // fits of a crowded database (issue 11, 1,000 distractors) had at most 6, true ones at least 7.
  int min_distinct_inliers = 7;
  // Matcher: "index" (shared approximate index, sub-linear in views) or "exhaustive" (every view
  // feature against every frame feature: the definition the index must agree with).
  std::string matcher = "index";
  IndexOptions index;
  // Tracking between reacquisitions and guided reacquisition (off in the paper preset).
  TrackOptions track;

  Status Check() const;

  // The paper's Table 2 configuration, literally: the one override of the structs' initialisers.
  static EngineOptions Paper();
  // The product's defaults (what measured best on real frames; see docs/TUNING.md): the structs'
  // initialisers, EngineOptions{} itself.
  static EngineOptions Defaults();
};

// "paper" or "default"; INVALID_ARGUMENT naming the preset otherwise.
StatusOr<EngineOptions> PresetOptions(const std::string& name);

// Who an option is for. Settings are what a deployer may change (documented in reacq-server
// --help and deploy/reacq-server.conf); tuning parameters are the values measurement chose, each
// with its provenance in docs/TUNING.md (settable for measurement, not for a deployment);
// experiments are alternatives under measurement, off the product's path.
enum class OptionTier { kSetting, kTuning, kExperiment };
const char* TierName(OptionTier tier);  // "setting", "tuning", "experiment"
// The names the setting and experiment tiers list (every other option is a tuning parameter).
std::vector<std::string> TieredOptionNames();

struct OptionInfo {
  std::string name;         // e.g. "s_min"
  std::string description;  // with unit
  std::string default_value;
  OptionTier tier = OptionTier::kTuning;
};

// The settable options, in a stable order, with the defaults of EngineOptions::Defaults().
std::vector<OptionInfo> DescribeOptions();
// True for the name of an option that was removed (tried and not adopted: docs/TUNING.md,
// "Removed"): SetOption refuses it saying so; the server's configuration ignores it with a
// warning, so that a configuration written for an older server still starts.
bool IsRemovedOption(const std::string& name);
// Sets one option by name (underscores or dashes); INVALID_ARGUMENT for an unknown name or an
// unparsable value (naming both). Range checks are left to Check().
Status SetOption(EngineOptions* options, const std::string& name, const std::string& value);
StatusOr<std::string> GetOption(const EngineOptions& options, const std::string& name);

}  // namespace reacq
