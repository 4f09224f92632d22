// report.html: one self-contained page (inline CSS, inline SVG plots, frames as base64 JPEG
// thumbnails): the summary table, recall against scale change, the number of views against
// time (paper Fig. 8), and a strip of annotated frames per sequence (reconstituted gesture in
// red, ground truth in green, as in the paper's Fig. 14), misses and false positives included.
#pragma once

#include <string>
#include <vector>

#include "core/common/status.h"
#include "tests/eval/flags.h"
#include "tests/eval/sequence.h"
#include "tests/eval/summary.h"

namespace reacq::eval {

// `sequences` are the loaded sequences the runs refer to (by name).
// `site_table`: the site protocol's table (PrintSiteTable), shown as text when not empty.
std::string RenderReport(const EvalConfig& config, const std::vector<RunGroup>& groups,
                         const std::vector<Sequence>& sequences, double wall_s,
                         const std::string& site_table = "");
Status WriteReport(const std::string& path, const EvalConfig& config,
                   const std::vector<RunGroup>& groups, const std::vector<Sequence>& sequences,
                   double wall_s, const std::string& site_table = "");

// The frames of a run shown in its strip: up to `count`, a few misses and false positives
// among mostly true positives (evenly spread over the sequence), in frame order. Indices into
// run.frames.
std::vector<size_t> SelectStripFrames(const SequenceRun& run, int count);

std::string Base64(const std::vector<unsigned char>& bytes);

}  // namespace reacq::eval
