// summary.json, the printed table, and the --check of results against thresholds.json.
#pragma once

#include <nlohmann/json.hpp>
#include <ostream>
#include <string>
#include <vector>

#include "core/common/status.h"
#include "tests/eval/flags.h"
#include "tests/eval/run.h"
#include "tests/eval/site.h"

namespace reacq::eval {

// The runs of one (method, stride), its sequences in order, and their aggregate.
struct RunGroup {
  std::string method;  // label
  std::string kind;
  int stride = 1;
  std::vector<const SequenceRun*> runs;
  Counts overall;
  double detect_ms_total = 0.0;
  double detect_cpu_ms_total = 0.0;
  int64_t frames_timed = 0;
};

std::vector<RunGroup> GroupRuns(const EvalConfig& config, const std::vector<SequenceRun>& runs);

// Views over time as change points [[frame, views], ...] (the first and last evaluated frame
// always included).
nlohmann::json ViewSeries(const SequenceRun& run);

nlohmann::json BuildSummary(const EvalConfig& config, const std::vector<RunGroup>& groups,
                            double wall_s);

// The table of every (method, stride, sequence) and overall, then recall by scale bin.
void PrintTable(const std::vector<RunGroup>& groups, std::ostream& out);

// The robustness protocols (--tre, --reverse, --sre): per (method, stride) and loaded
// sequence, the F1 of each variant run grouped by protocol, with the mean and the worst:
// "forward" (the teach start and the TRE starts), "backward" (--reverse), "starts" (both: the
// mean over starts the targets use) and "sre" (the perturbed gestures).
struct ProtocolStat {
  int runs = 0;
  double mean_f1 = 0, mean_precision = 0, mean_recall = 0;
  double worst_f1 = 0;
  std::string worst;  // the variant's tag ("" = the teach start)
};
struct RobustnessRow {
  std::string method;
  int stride = 1;
  std::string sequence;  // the loaded sequence
  ProtocolStat forward, backward, starts, sre;
};
std::vector<RobustnessRow> Robustness(const std::vector<RunGroup>& groups);
nlohmann::json RobustnessJson(const std::vector<RobustnessRow>& rows);
void PrintRobustnessTable(const std::vector<RunGroup>& groups, std::ostream& out);

// One site run (method "<label>@site" at a stride): how its database was built.
struct SiteSummary {
  std::string method;  // "<label>@site"
  int stride = 1;
  SiteStats stats;
  std::string error;
};

// summary.json "site": the protocol's settings and, per site run, the database it built.
void AddSiteSummary(const EvalConfig& config, const std::vector<SiteSummary>& sites,
                    nlohmann::json* summary);

// Each site run's sequences side by side with the one-object figures of the same run (same
// method, same stride) and with the one-object figures of an exhaustive-matcher method when the
// run has one: P, R, their differences in points, cross-detections and exclusivity decisions.
void PrintSiteTable(const std::vector<SiteSummary>& sites, const std::vector<RunGroup>& groups,
                    std::ostream& out);

struct CheckResult {
  bool passed = true;
  std::vector<std::string> lines;  // one per check: PASS/FAIL, what, measured vs minimum
};
// thresholds.json: {"checks": [{"method": "reacq", "stride": 1, "sequence": "tld_car" or
// "overall", "min_precision": 0.9, "min_recall": 0.5}, ...]}. A check whose run is missing
// fails. Errors: the file is missing or malformed (naming it).
// `set` names the array (default "checks").
StatusOr<CheckResult> CheckThresholds(const nlohmann::json& summary, const std::string& path,
                                      const std::string& set = "checks");

}  // namespace reacq::eval
