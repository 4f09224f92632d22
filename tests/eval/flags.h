// reacq-eval's command line: methods, strides, output, and every engine option as a flag
// (DescribeOptions: `--s_min 0.85`, `--s-min=0.85`), after a preset (`--preset paper|default`).
#pragma once

#include <string>
#include <utility>
#include <vector>

#include "core/common/status.h"
#include "tests/eval/methods.h"

namespace reacq::eval {

struct EvalConfig {
  std::vector<MethodSpec> methods;  // in the order given
  std::vector<int> strides = {1};
  int max_frames = 0;  // 0 = every frame of the sequence
  std::string out_dir = "results";
  std::string preset = "default";
  std::vector<std::pair<std::string, std::string>> overrides;  // engine options, all methods
  std::vector<std::string> sequence_dirs;                      // as given (not yet expanded)
  int jobs = 1;
  int strip_frames = 8;  // annotated frames per sequence in the report (first method)
  bool write_report = true;
  // After each engine method's stride-1 pass, detect again on every 10th frame with the grown
  // model, no tracks and no augmentation (RunSequence's revisit pass).
  bool revisit = false;
  // The robustness protocols (ProtocolVariants): TRE starts per sequence (1 = the teach frame
  // only), each start also played backward, and the perturbed teach gestures of SRE. Each
  // variant is a sequence of its own ("<seq>~<tag>") in every output; the site protocol runs
  // the loaded sequences only.
  int tre = 1;
  bool reverse = false;
  bool sre = false;
  // Each sequence also played with its frames resized by each of these factors (e.g. 0.5: the
  // object as a camera twice as far sees it): a sequence of its own, "<seq>@x<f>", with every
  // protocol's variants; never part of the site protocol (ScaledSequence).
  std::vector<double> scales;
  // The site protocol (tests/eval/site.h): besides the one-object runs, each engine method runs
  // every sequence against one database holding all their objects plus `distractors` others
  // cut from `distractor_pool` (method "<label>@site").
  bool site = false;
  int distractors = 100;
  uint64_t distractor_seed = 1;
  std::vector<std::string> distractor_pool;  // as given; empty = DefaultDistractorPool()
  bool progress = true;
  std::string log_level = "warn";  // the engine's spdlog level
  std::string check_file;          // thresholds.json to check the results against
  std::string check_set = "checks";  // which array of it (e.g. "site_checks")
  std::string command_line;
  bool help = false;
};

// Errors name the flag and the value (INVALID_ARGUMENT), and suggest the closest option names for
// an unknown flag.
StatusOr<EvalConfig> ParseFlags(const std::vector<std::string>& args);

std::string HelpText();

// Output folder of a (method, stride): OUT itself when the run has one method and one stride
// and no site or revisit runs (OUT/<seq>.detections.csv, as the issue specifies), else
// OUT/<method>/stride<K>.
std::string RunDir(const EvalConfig& config, const std::string& method_label, int stride);

}  // namespace reacq::eval
