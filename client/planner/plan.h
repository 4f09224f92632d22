// Planning of a parsed command against the objects the server knows, in the manner of Tellex
// et al.'s Generalized Grounding Graphs: every noun phrase grounds to named objects with a
// score; a relation ("next to the generator") scores each candidate target against the
// relation's landmark, from the objects' world estimates where both have one, else from their
// last image positions on the same camera, else not at all (then the candidates are listed and
// the step is ambiguous); the landmark is never the target. A plan is "ok" only when every
// step's object is grounded with a clear margin over the next candidate. No gRPC here, so that
// the corpus test runs on it directly.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "client/planner/grounding.h"
#include "client/planner/language.h"

namespace reacq::planner {

// The server's world estimate of an object: where the robot stood when it saw it, and the
// heading from the robot to the object (x forward along heading 0, y to its left).
struct WorldPosition {
  double x_m = 0, y_m = 0, z_m = 0, heading_rad = 0;
};

// Where the object was last seen in an image: its region's centre and size, px.
struct ImagePosition {
  std::string camera_id;
  double cx = 0, cy = 0, width = 0, height = 0;
};

struct WorldObject {
  int64_t id = 0;
  std::string name;
  std::optional<WorldPosition> world;
  std::optional<ImagePosition> image;
};

struct PlanOptions {
  GroundingOptions grounding;
  // The object is taken this far from where the robot stood, along the heading.
  double view_distance_m = 2.0;
  // "next to": relation score exp(-(d / near_scale_m)^2).
  double near_scale_m = 4.0;
  // "on", "under": exp(-(d / on_scale_m)^2) (heights are not known: only closeness).
  double on_scale_m = 1.0;
  // left of / right of / in front of / behind: logistic in the offset, this wide (m).
  double side_scale_m = 0.5;
  // In the image: "next to" within this many object sizes.
  double image_near_scale = 3.0;
  // A relation scoring below this does not hold.
  double min_relation = 0.3;
  // The best candidate (lexical x relation score) must beat the next by this much.
  double relation_margin = 0.15;
  std::string Check() const;  // "" or the bad field
};

struct PlanStep {
  Action action = Action::kFind;
  GroundingStatus status = GroundingStatus::kUnknown;
  std::string expression;  // the object's words as said
  Candidate object;        // id 0 when not grounded (and for stop)
  bool has_destination = false;
  std::string destination_expression;
  Candidate destination;  // put / bring / move: where to
  Candidate landmark;     // the landmark of the object's relation (id 0: none)
  Relation relation = Relation::kNone;
  double score = 0.0;  // the object's grounding score
  // Not ok: the candidates of the part that is not grounded, best first; ok: the object's.
  std::vector<Candidate> candidates;
  std::string question;  // ambiguous: "which crate: the engine crate or the red crate?"
  std::string message;   // not ok: why
  // Not ok: which part is not grounded: "object", "destination", or "reading" (the clause's
  // readings disagree); "" when ok.
  std::string unresolved;
};

struct Plan {
  // "ok", "ambiguous", "unknown", "refused" (negated: nothing to do), "not_understood".
  std::string status;
  std::string message;
  std::string question;  // the first ambiguous step's
  std::vector<PlanStep> steps;
  std::vector<Candidate> excluded;   // objects a negation ruled out
  std::vector<std::string> refused;  // the negated clauses, as said
  int64_t last_object_id = 0;        // what the next command's "it" refers to (0: nothing)
};

// Plans `command`. `context_object_id` is what "it" means before any clause names an object
// (the last object grounded by an earlier command; 0 = nothing).
Plan MakePlan(std::string_view command, const std::vector<WorldObject>& objects,
              int64_t context_object_id = 0, const PlanOptions& options = {});

// The score in [0, 1] of "target RELATION landmark", or NaN when the positions do not tell
// (no world estimate for both, and no image position on the same camera; or in front of /
// behind from an image).
double RelationScore(Relation relation, const WorldObject& target, const WorldObject& landmark,
                     const PlanOptions& options = {});

}  // namespace reacq::planner
