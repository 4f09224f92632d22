// Grounding of a referring expression ("the pallet of tires", "tire palet", "the washer")
// against the names of the objects the server knows. No gRPC here, so that the corpus test runs
// on it directly.
//
// Both the expression and every name go through the same normalisation: lower case, punctuation
// and filler words dropped, plurals singularised, a small synonym table applied ("tyre" -> "tire",
// "washer" -> "washing machine"). They are then compared as bags of words (word order does not
// matter), each word matching its best partner within a small edit distance (typos), and also as
// one joined string ("fork lift" = "forklift"). When no name matches the words as said, WordNet
// (lexicon.h) is evidence: a synonym of a phrase of the expression ("wastebin" -> "trash can",
// weight 0.85) or a hypernym of the name's head ("the computer" for "laptop", 0.8 less 0.04 a
// level), scored below an exact match and never making a name plausible unless every word of
// the expression is accounted for.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace reacq::planner {

// An object the expression may refer to.
struct NamedObject {
  int64_t id = 0;
  std::string name;
};

struct GroundingOptions {
  // A candidate below this score is not a match (the expression is unknown), in [0, 1] --
  // unless its name holds every word of the expression exactly ("the cylinder" for "yellow gas
  // cylinder").
  double min_score = 0.6;
  // A runner-up within this much of the best, in score units, makes the expression ambiguous.
  double ambiguity_margin = 0.1;
  // Number of closest names reported for an unknown expression.
  int max_closest = 3;
  // Check() returns an error message naming the bad field, or "" when valid.
  std::string Check() const;
};

enum class GroundingStatus { kOk, kAmbiguous, kUnknown };
const char* GroundingStatusName(GroundingStatus status);  // "ok", "ambiguous", "unknown"

struct Candidate {
  int64_t id = 0;
  std::string name;
  double score = 0.0;  // in [0, 1]; 1 = the same words
};

struct GroundingResult {
  GroundingStatus status = GroundingStatus::kUnknown;
  // kOk: the object. kAmbiguous/kUnknown: empty (id 0).
  Candidate object;
  // kOk: every plausible candidate, best first. kAmbiguous: the confusable ones: every name
  // that holds all the words of the expression when several do ("the graffiti": "chicken
  // graffiti", "old man graffiti"), else those within ambiguity_margin of the best.
  // kUnknown: the max_closest closest names (none plausible), best first.
  std::vector<Candidate> candidates;
  std::vector<std::string> expression_words;  // the normalised expression, for explanations
};

// The normalised words of an expression or a name, in order.
std::vector<std::string> NormalizeWords(std::string_view text);

// How well `expression` refers to `name`, in [0, 1].
double GroundingScore(std::string_view expression, std::string_view name);

// Grounds `expression` against `objects`. An empty expression (only filler) is unknown.
// Never returns an object that is not in `objects`.
GroundingResult Ground(std::string_view expression, const std::vector<NamedObject>& objects,
                       const GroundingOptions& options = {});

}  // namespace reacq::planner
