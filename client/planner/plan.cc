#include "client/planner/plan.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <set>
#include <sstream>

namespace reacq::planner {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

double Logistic(double x) { return 1.0 / (1.0 + std::exp(-x)); }

struct Point {
  double x = 0, y = 0;
};

// The object's approximate position: view_distance_m along the heading from where the robot
// stood.
Point WorldPoint(const WorldPosition& w, const PlanOptions& options) {
  return {w.x_m + options.view_distance_m * std::cos(w.heading_rad),
          w.y_m + options.view_distance_m * std::sin(w.heading_rad)};
}

// A noun phrase's grounding.
struct NpGrounding {
  GroundingStatus status = GroundingStatus::kUnknown;
  Candidate object;
  std::vector<Candidate> candidates;
  Candidate landmark;
  Relation relation = Relation::kNone;
  double score = 0.0;
  std::string message, question;
};

std::string OrList(const std::vector<Candidate>& candidates) {
  std::string s;
  for (size_t i = 0; i < candidates.size(); ++i) {
    if (i > 0) s += i + 1 == candidates.size() ? " or " : ", ";
    s += "the " + candidates[i].name;
  }
  return s;
}

// The noun a question names ("which crate: ..."): the last naming word of the expression.
std::string HeadNoun(const std::string& expression) {
  const std::vector<std::string> words = NormalizeWords(expression);
  static const std::set<std::string> kEmpty = {"one", "thing", "object", "item", "stuff"};
  for (auto it = words.rbegin(); it != words.rend(); ++it) {
    if (!kEmpty.count(*it)) return *it;
  }
  return "one";
}

NpGrounding Ambiguous(std::vector<Candidate> candidates, const std::string& expression,
                      const std::string& why) {
  NpGrounding g;
  g.status = GroundingStatus::kAmbiguous;
  g.candidates = std::move(candidates);
  g.question = "which " + HeadNoun(expression) + ": " + OrList(g.candidates) + "?";
  g.message = "\"" + expression + "\" is ambiguous" + (why.empty() ? "" : " (" + why + ")") + ": " +
              g.question;
  return g;
}

NpGrounding Unknown(const std::string& message, std::vector<Candidate> closest = {}) {
  NpGrounding g;
  g.status = GroundingStatus::kUnknown;
  g.message = message;
  g.candidates = std::move(closest);
  return g;
}

// The question for a part of a command that names nothing known while the rest is grounded:
// "where should the engine crate go? I know no "the truck" (closest: ...)".
std::string UnknownQuestion(const std::string& expression, const std::vector<Candidate>& closest,
                            const std::string& what) {
  std::string q = what + "? no known object matches \"" + expression + "\"";
  if (!closest.empty()) q += "; the closest: " + OrList(closest);
  return q;
}

NpGrounding Ok(const Candidate& object, std::vector<Candidate> candidates) {
  NpGrounding g;
  g.status = GroundingStatus::kOk;
  g.object = object;
  g.score = object.score;
  g.candidates = std::move(candidates);
  return g;
}

double Round3(double v) { return std::round(v * 1000.0) / 1000.0; }

class Grounder {
 public:
  Grounder(const std::vector<WorldObject>& objects, const PlanOptions& options)
      : objects_(objects), options_(options) {
    for (const WorldObject& o : objects_) by_id_[o.id] = &o;
  }

  // `antecedent`: what a pronoun refers to (nullptr: nothing).
  NpGrounding Ground(const NounPhrase& np, const NpGrounding* antecedent,
                     const std::set<int64_t>& excluded_ids) const {
    if (np.pronoun) {
      if (antecedent != nullptr) return *antecedent;
      return Unknown("\"" + np.text + "\" refers to no object yet: name the object");
    }
    if (!np.unsupported.empty()) {
      return Unknown("\"" + np.unsupported + "\" is not understood (\"" + np.text +
                     "\"): name the object, or say next to / left of / in front of ...");
    }
    if (!np.alternatives.empty()) return Either(np, antecedent, excluded_ids);
    std::set<int64_t> excluded = excluded_ids;
    for (const NounPhrase& ex : np.excluded) {
      const NpGrounding g = Ground(ex, antecedent, {});
      if (g.status == GroundingStatus::kOk) {
        excluded.insert(g.object.id);
      } else if (g.status == GroundingStatus::kAmbiguous) {
        NpGrounding a = Ambiguous(g.candidates, ex.text, "which one is ruled out");
        return a;
      }
      // An unknown exclusion ("not the sofa") rules nothing out.
    }
    NpGrounding landmark;
    const bool has_landmark = !np.landmark.empty();
    if (has_landmark) {
      landmark = Ground(np.landmark[0], antecedent, {});
      if (landmark.status != GroundingStatus::kOk) {
        landmark.message = "the landmark of \"" + np.text + " " + np.relation_words + " " +
                           np.landmark[0].text + "\": " + landmark.message;
        return landmark;
      }
      excluded.insert(landmark.object.id);  // the landmark is never the target
    }
    std::vector<NamedObject> pool;
    for (const WorldObject& o : objects_) {
      if (!excluded.count(o.id)) pool.push_back({o.id, o.name});
    }
    // Lexical candidates.
    std::vector<Candidate> lexical;
    if (np.empty_head) {
      for (const NamedObject& o : pool) lexical.push_back({o.id, o.name, 0.5});
      if (lexical.empty()) return Unknown("nothing is left once the exclusions are ruled out");
      if (np.relation == Relation::kNone) {
        if (lexical.size() == 1) return Ok(lexical[0], lexical);
        return Ambiguous(lexical, "one", "");
      }
    } else {
      const GroundingResult r = planner::Ground(np.text, pool, options_.grounding);
      if (r.status == GroundingStatus::kUnknown) {
        std::string m =
            objects_.empty()
                ? "no object is known to the server yet: teach \"" + np.text + "\" first"
            : r.candidates.empty()
                ? "no known object matches \"" + np.text + "\""
                : "no known object matches \"" + np.text + "\"; closest: " + OrList(r.candidates);
        if (!np.excluded.empty() && pool.size() < objects_.size())
          m += " (once the exclusions are ruled out)";
        return Unknown(m, r.candidates);
      }
      if (np.relation == Relation::kNone) {
        if (r.status == GroundingStatus::kOk) return Ok(r.object, r.candidates);
        return Ambiguous(r.candidates, np.text, "");
      }
      lexical = r.candidates;
    }
    // "the left door" when an object is named "left door": the name, not the position.
    if (!np.text_with_side.empty()) {
      const std::string side = np.relation == Relation::kLeftmost ? "left" : "right";
      bool named = false;
      for (const NamedObject& o : pool) {
        for (const std::string& w : NormalizeWords(o.name)) named = named || w == side;
      }
      if (named) {
        const GroundingResult r = planner::Ground(np.text_with_side, pool, options_.grounding);
        if (r.status == GroundingStatus::kOk) return Ok(r.object, r.candidates);
        if (r.status == GroundingStatus::kAmbiguous) return Ambiguous(r.candidates, np.text, "");
        return Unknown("no known object matches \"" + np.text_with_side + "\"", r.candidates);
      }
    }
    NpGrounding g = np.relation == Relation::kLeftmost || np.relation == Relation::kRightmost
                        ? Extreme(np, lexical)
                    : np.superlative && np.relation == Relation::kNear
                        ? Nearest(np, lexical, landmark)
                        : Related(np, lexical, landmark);
    g.relation = np.relation;
    if (has_landmark) g.landmark = landmark.object;
    return g;
  }

 private:
  // "the generator or the washing machine": ok only when every alternative is the same object.
  NpGrounding Either(const NounPhrase& np, const NpGrounding* antecedent,
                     const std::set<int64_t>& excluded_ids) const {
    std::vector<Candidate> all;
    std::set<int64_t> seen;
    for (const NounPhrase& alt : np.alternatives) {
      NpGrounding g = Ground(alt, antecedent, excluded_ids);
      std::vector<Candidate> found;
      if (g.status == GroundingStatus::kOk) found.push_back(g.object);
      if (g.status == GroundingStatus::kAmbiguous) found = g.candidates;
      for (const Candidate& c : found) {
        if (seen.insert(c.id).second) all.push_back(c);
      }
    }
    if (all.empty()) return Unknown("no known object matches \"" + np.text + "\"");
    if (all.size() == 1) return Ok(all[0], all);
    return Ambiguous(all, np.text, "one or the other");
  }

  // "the barrel on the left": the extreme candidate, by image x on one camera or by world
  // position across the view.
  NpGrounding Extreme(const NounPhrase& np, const std::vector<Candidate>& lexical) const {
    if (lexical.size() == 1) return Ok(lexical[0], lexical);
    const bool left = np.relation == Relation::kLeftmost;
    // Names that say a side ("left door", "right door") must agree with the positions.
    std::vector<Candidate> side_named;
    bool any_side_name = false;
    for (const Candidate& c : lexical) {
      for (const std::string& w : NormalizeWords(c.name)) {
        any_side_name = any_side_name || w == "left" || w == "right";
        if (w == (left ? "left" : "right")) side_named.push_back(c);
      }
    }
    if (any_side_name) {
      NpGrounding by_position = ExtremeByPosition(np, lexical, left);
      if (side_named.size() == 1 && by_position.status == GroundingStatus::kOk &&
          by_position.object.id == side_named[0].id) {
        return by_position;
      }
      if (side_named.size() == 1 && by_position.status != GroundingStatus::kOk) {
        return Ok(side_named[0], lexical);
      }
      return Ambiguous(lexical, np.text, "the names and the positions disagree on the sides");
    }
    return ExtremeByPosition(np, lexical, left);
  }

  NpGrounding ExtremeByPosition(const NounPhrase& np, const std::vector<Candidate>& lexical,
                                bool left) const {
    std::vector<std::pair<double, Candidate>> keyed;  // larger key = more to that side
    double scale = 0;
    std::vector<double> along;
    bool image = true, world = true;
    std::string camera;
    for (const Candidate& c : lexical) {
      const WorldObject& o = *by_id_.at(c.id);
      if (!o.image || (!camera.empty() && o.image->camera_id != camera)) image = false;
      if (o.image && camera.empty()) camera = o.image->camera_id;
      if (!o.world) world = false;
    }
    if (image) {
      for (const Candidate& c : lexical) {
        const ImagePosition& p = *by_id_.at(c.id)->image;
        keyed.push_back({left ? -p.cx : p.cx, c});
        scale += 0.5 * p.width / static_cast<double>(lexical.size());
      }
    } else if (world) {
      double heading = 0;
      for (const Candidate& c : lexical) heading += by_id_.at(c.id)->world->heading_rad;
      heading /= static_cast<double>(lexical.size());
      for (const Candidate& c : lexical) {
        const Point p = WorldPoint(*by_id_.at(c.id)->world, options_);
        const double lateral = -std::sin(heading) * p.x + std::cos(heading) * p.y;  // + = left
        keyed.push_back({left ? lateral : -lateral, c});
        along.push_back(std::cos(heading) * p.x + std::sin(heading) * p.y);
      }
      // Side by side only when the depths differ less than the sides do.
      const auto [lo, hi] = std::minmax_element(along.begin(), along.end());
      scale = std::max(1.0, 0.5 * (*hi - *lo));
    } else {
      return Ambiguous(lexical, np.text,
                       "no common camera or world positions tell which is on the " +
                           std::string(left ? "left" : "right"));
    }
    std::stable_sort(keyed.begin(), keyed.end(),
                     [](const auto& a, const auto& b) { return a.first > b.first; });
    if (keyed[0].first - keyed[1].first < scale) {
      std::vector<Candidate> close;
      for (const auto& [k, c] : keyed) {
        if (keyed[0].first - k < scale) close.push_back(c);
      }
      return Ambiguous(close, np.text, "side by side");
    }
    return Ok(keyed[0].second, lexical);
  }

  // "the crate closest to the red truck": the nearest candidate, clearly nearer than the next.
  NpGrounding Nearest(const NounPhrase& np, const std::vector<Candidate>& lexical,
                      const NpGrounding& landmark) const {
    const WorldObject& l = *by_id_.at(landmark.object.id);
    std::vector<std::pair<double, Candidate>> by_distance;
    bool unknown = false, in_image = false;
    for (const Candidate& c : lexical) {
      const WorldObject& t = *by_id_.at(c.id);
      double d = kNaN;
      if (t.world && l.world) {
        const Point a = WorldPoint(*t.world, options_), b = WorldPoint(*l.world, options_);
        d = std::hypot(a.x - b.x, a.y - b.y);
      } else if (t.image && l.image && t.image->camera_id == l.image->camera_id) {
        const double size = std::max(
            1.0, 0.25 * (t.image->width + t.image->height + l.image->width + l.image->height));
        d = std::hypot(t.image->cx - l.image->cx, t.image->cy - l.image->cy) / size;
        in_image = true;
      }
      unknown = unknown || std::isnan(d);
      by_distance.push_back({d, c});
    }
    if (lexical.size() == 1) return Ok(lexical[0], lexical);
    if (unknown) {
      return Ambiguous(lexical, np.text,
                       "their distances to the " + landmark.object.name + " are not known");
    }
    const bool far = np.superlative_far;
    std::stable_sort(by_distance.begin(), by_distance.end(), [far](const auto& a, const auto& b) {
      return far ? a.first > b.first : a.first < b.first;
    });
    const double d1 = by_distance[0].first, d2 = by_distance[1].first;
    const double gap = in_image ? 0.5 : 1.0;  // object sizes or metres
    if (far) {
      // The farthest must be clearly farther: 1.5 times the next, and by the gap.
      if (d1 < 1.5 * d2 || d1 - d2 < gap) {
        std::vector<Candidate> close;
        for (const auto& [d, c] : by_distance) {
          if (d * 1.5 > d1 || d1 - d < gap) close.push_back(c);
        }
        return Ambiguous(close, np.text, "about as far from the " + landmark.object.name);
      }
      std::vector<Candidate> ranked;
      for (const auto& [d, c] : by_distance) ranked.push_back(c);
      return Ok(ranked[0], ranked);
    }
    if (d2 < 1.5 * d1 || d2 - d1 < gap) {
      std::vector<Candidate> close;
      for (const auto& [d, c] : by_distance) {
        if (d < 1.5 * d1 || d - d1 < gap) close.push_back(c);
      }
      return Ambiguous(close, np.text, "about as far from the " + landmark.object.name);
    }
    std::vector<Candidate> ranked;
    for (const auto& [d, c] : by_distance) ranked.push_back(c);
    return Ok(ranked[0], ranked);
  }

  // Scores each candidate by its relation to the landmark.
  NpGrounding Related(const NounPhrase& np, const std::vector<Candidate>& lexical,
                      const NpGrounding& landmark) const {
    const WorldObject& l = *by_id_.at(landmark.object.id);
    struct Scored {
      Candidate c;
      double relation;  // NaN: not known
      double combined;
    };
    std::vector<Scored> scored;
    bool any_unknown = false;
    for (const Candidate& c : lexical) {
      double r = RelationScore(np.relation, *by_id_.at(c.id), l, options_);
      if (np.relation_negated && !std::isnan(r)) r = 1.0 - r;
      any_unknown = any_unknown || std::isnan(r);
      scored.push_back({c, r, std::isnan(r) ? kNaN : c.score * r});
    }
    const std::string rel = std::string(np.relation_negated ? "not " : "") + np.relation_words;
    if (scored.size() == 1) {
      const Scored& s = scored[0];
      if (std::isnan(s.relation)) return Ok(s.c, {s.c});  // the only one: the relation is moot
      if (s.relation < options_.min_relation) {
        return Unknown("the " + s.c.name + " is not " + rel + " the " + landmark.object.name +
                           " (relation score " + std::to_string(Round3(s.relation)).substr(0, 5) +
                           "), and nothing else is \"" + np.text + "\"",
                       {s.c});
      }
      Candidate c = s.c;
      c.score = s.combined;
      return Ok(c, {c});
    }
    if (any_unknown) {
      std::vector<Candidate> all;
      for (const Scored& s : scored) all.push_back(s.c);
      return Ambiguous(all, np.text,
                       "their positions cannot be compared with the " + landmark.object.name +
                           "'s: no world estimates and no common camera");
    }
    std::stable_sort(scored.begin(), scored.end(),
                     [](const Scored& a, const Scored& b) { return a.combined > b.combined; });
    std::vector<Candidate> ranked;
    for (const Scored& s : scored) {
      Candidate c = s.c;
      c.score = s.combined;
      ranked.push_back(c);
    }
    if (scored[0].relation < options_.min_relation) {
      return Unknown(
          "nothing that is \"" + np.text + "\" is " + rel + " the " + landmark.object.name, ranked);
    }
    if (scored[0].combined - scored[1].combined < options_.relation_margin) {
      std::vector<Candidate> close;
      for (const Candidate& c : ranked) {
        if (ranked[0].score - c.score < options_.relation_margin) close.push_back(c);
      }
      return Ambiguous(close, np.text,
                       "as " + rel + " the " + landmark.object.name + " as each other");
    }
    return Ok(ranked[0], ranked);
  }

  const std::vector<WorldObject>& objects_;
  const PlanOptions& options_;
  std::map<int64_t, const WorldObject*> by_id_;
};

GroundingStatus Worst(GroundingStatus a, GroundingStatus b) {
  auto rank = [](GroundingStatus s) {
    return s == GroundingStatus::kUnknown ? 2 : s == GroundingStatus::kAmbiguous ? 1 : 0;
  };
  return rank(a) >= rank(b) ? a : b;
}

struct ClauseResult {
  std::vector<PlanStep> steps;
  NpGrounding antecedent;  // what a following "it" refers to
  bool has_antecedent = false;
  std::vector<NpGrounding> all;  // every object of the clause: what "them" refers to
  bool failed = false;           // some noun phrase grounds to nothing
};

ClauseResult PlanClause(const Clause& clause, const Grounder& grounder,
                        const NpGrounding* antecedent, const std::vector<NpGrounding>& previous,
                        const std::set<int64_t>& excluded) {
  ClauseResult out;
  if (clause.action == Action::kStop) {
    PlanStep step;
    step.action = Action::kStop;
    step.status = GroundingStatus::kOk;
    step.score = 1.0;
    out.steps.push_back(step);
    return out;
  }
  std::vector<NpGrounding> objects;
  std::vector<NounPhrase> phrases;  // one per grounding
  for (const NounPhrase& np : clause.objects) {
    if (np.pronoun && previous.size() > 1) {
      if (np.plural) {
        // "pick up the red crate and the engine crate and put them on the truck"
        for (const NpGrounding& g : previous) {
          objects.push_back(g);
          phrases.push_back(np);
        }
      } else {
        // "... and put it on the truck": which of them?
        std::vector<Candidate> which;
        for (const NpGrounding& g : previous) {
          if (g.status == GroundingStatus::kOk) which.push_back(g.object);
        }
        objects.push_back(which.size() > 1
                              ? Ambiguous(which, "one", "\"" + np.text + "\" after several objects")
                              : grounder.Ground(np, antecedent, excluded));
        phrases.push_back(np);
      }
      continue;
    }
    objects.push_back(grounder.Ground(np, antecedent, excluded));
    phrases.push_back(np);
  }
  out.all = objects;
  if (!objects.empty()) {
    out.antecedent = objects.back();
    out.has_antecedent = true;
  }
  std::optional<NpGrounding> destination;
  if (!clause.destination.empty()) {
    // The destination may be "it" too ("pick up the crate and put the tire on it").
    destination = grounder.Ground(clause.destination[0], antecedent, {});
  }
  if (clause.action == Action::kTopic) {
    for (const NpGrounding& g : objects) out.failed |= g.status == GroundingStatus::kUnknown;
    return out;
  }
  for (size_t i = 0; i < objects.size(); ++i) {
    const NpGrounding& g = objects[i];
    PlanStep step;
    step.action = clause.action;
    step.expression = phrases[i].text;
    step.status = g.status;
    step.relation = g.relation;
    step.landmark = g.landmark;
    if (g.status == GroundingStatus::kOk) {
      step.object = g.object;
      step.score = g.score;
    }
    step.candidates = g.candidates;
    step.question = g.question;
    step.message = g.message;
    if (g.status != GroundingStatus::kOk) step.unresolved = "object";
    if (destination) {
      step.has_destination = true;
      step.destination_expression = clause.destination[0].text;
      if (destination->status == GroundingStatus::kOk) step.destination = destination->object;
      if (step.status == GroundingStatus::kOk && destination->status != GroundingStatus::kOk) {
        step.candidates = destination->candidates;
        step.question = destination->question;
        step.message = "destination: " + destination->message;
        step.unresolved = "destination";
        // The object is grounded, where it goes is not known: ask about that part only.
        if (destination->status == GroundingStatus::kUnknown) {
          step.question = UnknownQuestion(clause.destination[0].text, destination->candidates,
                                          "where should the " + step.object.name + " go");
        }
      }
      step.status = Worst(step.status, destination->status);
      if (step.status == GroundingStatus::kOk && step.destination.id == step.object.id) {
        step.status = GroundingStatus::kUnknown;
        step.unresolved = "destination";
        step.message = "cannot " + std::string(ActionName(clause.action)) + " the " +
                       step.object.name + " " + clause.destination_words + " itself";
      }
    }
    out.failed |= step.status == GroundingStatus::kUnknown;
    out.steps.push_back(step);
  }
  return out;
}

bool SameSteps(const ClauseResult& a, const ClauseResult& b, bool with_destination) {
  if (a.steps.size() != b.steps.size()) return false;
  for (size_t i = 0; i < a.steps.size(); ++i) {
    if (a.steps[i].status != GroundingStatus::kOk || b.steps[i].status != GroundingStatus::kOk ||
        a.steps[i].object.id != b.steps[i].object.id) {
      return false;
    }
    if (with_destination && (a.steps[i].has_destination != b.steps[i].has_destination ||
                             a.steps[i].destination.id != b.steps[i].destination.id)) {
      return false;
    }
  }
  return true;
}

// One result for a clause with several readings: the only one that grounds; or the one they
// all agree on; else ambiguous.
ClauseResult ChooseReading(const std::vector<ClauseResult>& readings, const std::string& text) {
  std::vector<const ClauseResult*> grounded;
  for (const ClauseResult& r : readings) {
    if (!r.failed) grounded.push_back(&r);
  }
  if (grounded.empty()) return readings.front();
  if (grounded.size() == 1) return *grounded.front();
  bool agree = true;
  for (const ClauseResult* r : grounded) agree = agree && SameSteps(*grounded[0], *r, false);
  if (agree) {
    // The same object either way: prefer the reading that says where it goes.
    for (const ClauseResult* r : grounded) {
      if (!r->steps.empty() && r->steps[0].has_destination) return *r;
    }
    return *grounded.front();
  }
  ClauseResult out = *grounded.front();
  for (const PlanStep& s : out.steps) {
    if (s.status != GroundingStatus::kOk) return out;  // already a question to ask
  }
  std::vector<Candidate> options;
  std::set<int64_t> seen;
  for (const ClauseResult* r : grounded) {
    for (const PlanStep& s : r->steps) {
      for (const Candidate& c : {s.object, s.destination}) {
        if (c.id != 0 && seen.insert(c.id).second) options.push_back(c);
      }
    }
  }
  for (PlanStep& s : out.steps) {
    s.status = GroundingStatus::kAmbiguous;
    s.object = {};
    s.candidates = options;
    s.question = "\"" + text + "\" can be read in more than one way: which do you mean, " +
                 OrList(options) + "?";
    s.message = s.question;
    s.unresolved = "reading";
  }
  out.has_antecedent = false;
  return out;
}

}  // namespace

std::string PlanOptions::Check() const {
  std::ostringstream err;
  const std::string g = grounding.Check();
  if (!g.empty()) return g;
  if (!(view_distance_m >= 0))
    err << "view_distance_m must be >= 0, got " << view_distance_m;
  else if (!(near_scale_m > 0))
    err << "near_scale_m must be > 0, got " << near_scale_m;
  else if (!(on_scale_m > 0))
    err << "on_scale_m must be > 0, got " << on_scale_m;
  else if (!(side_scale_m > 0))
    err << "side_scale_m must be > 0, got " << side_scale_m;
  else if (!(image_near_scale > 0))
    err << "image_near_scale must be > 0, got " << image_near_scale;
  else if (!(min_relation >= 0 && min_relation < 1))
    err << "min_relation must be in [0, 1), got " << min_relation;
  else if (!(relation_margin >= 0 && relation_margin < 1))
    err << "relation_margin must be in [0, 1), got " << relation_margin;
  return err.str();
}

double RelationScore(Relation relation, const WorldObject& target, const WorldObject& landmark,
                     const PlanOptions& options) {
  if (target.world && landmark.world) {
    const Point t = WorldPoint(*target.world, options);
    const Point l = WorldPoint(*landmark.world, options);
    const double dx = t.x - l.x, dy = t.y - l.y;
    const double d = std::hypot(dx, dy);
    // Seen from where the robot saw the landmark: forward along its heading, left across it.
    const double h = landmark.world->heading_rad;
    const double along = std::cos(h) * dx + std::sin(h) * dy;
    const double lateral = -std::sin(h) * dx + std::cos(h) * dy;
    const double near = std::exp(-std::pow(d / options.near_scale_m, 2));
    const double around = std::exp(-std::pow(d / (2.0 * options.near_scale_m), 2));
    const double s = options.side_scale_m;
    switch (relation) {
      case Relation::kNear:
        return near;
      case Relation::kOn:
      case Relation::kUnder:
        return std::exp(-std::pow(d / options.on_scale_m, 2));
      case Relation::kLeftOf:
        return Logistic(lateral / s) * around;
      case Relation::kRightOf:
        return Logistic(-lateral / s) * around;
      case Relation::kInFrontOf:
        return Logistic(-along / s) * around;
      case Relation::kBehind:
        return Logistic(along / s) * around;
      default:
        return kNaN;
    }
  }
  if (target.image && landmark.image && target.image->camera_id == landmark.image->camera_id) {
    const ImagePosition& t = *target.image;
    const ImagePosition& l = *landmark.image;
    const double size =
        std::max(1.0, 0.25 * (t.width + t.height + l.width + l.height));  // px per object size
    const double dx = (t.cx - l.cx) / size, dy = (t.cy - l.cy) / size;
    const double d = std::hypot(dx, dy);
    const double around = std::exp(-std::pow(d / (2.0 * options.image_near_scale), 2));
    switch (relation) {
      case Relation::kNear:
        return std::exp(-std::pow(d / options.image_near_scale, 2));
      case Relation::kLeftOf:
        return Logistic(-dx / 0.5) * around;
      case Relation::kRightOf:
        return Logistic(dx / 0.5) * around;
      case Relation::kOn:  // above it in the image, and over it
        return Logistic(-dy / 0.3) * std::exp(-dx * dx);
      case Relation::kUnder:
        return Logistic(dy / 0.3) * std::exp(-dx * dx);
      default:
        return kNaN;  // in front of / behind: an image does not tell
    }
  }
  return kNaN;
}

Plan MakePlan(std::string_view command, const std::vector<WorldObject>& objects,
              int64_t context_object_id, const PlanOptions& options) {
  Plan plan;
  const auto parsed = ParseCommand(command);
  if (!parsed.ok()) {
    plan.status = "not_understood";
    plan.message = parsed.status().message();
    return plan;
  }
  const Grounder grounder(objects, options);
  // "it" before any clause names an object: the context's object.
  NpGrounding context;
  bool has_context = false;
  for (const WorldObject& o : objects) {
    if (context_object_id != 0 && o.id == context_object_id) {
      context = Ok({o.id, o.name, 1.0}, {{o.id, o.name, 1.0}});
      has_context = true;
    }
  }
  // Negated clauses first: what they name is ruled out of the others ("don't go to the red
  // truck, go to the blue truck").
  std::set<int64_t> excluded;
  for (const ParsedClause& pc : parsed->clauses) {
    const Clause& c = pc.readings.front();
    if (!c.negated) continue;
    plan.refused.push_back(pc.text);
    for (const NounPhrase& np : c.objects) {
      const NpGrounding g = grounder.Ground(np, has_context ? &context : nullptr, {});
      if (g.status == GroundingStatus::kOk && excluded.insert(g.object.id).second) {
        plan.excluded.push_back(g.object);
      }
    }
  }
  NpGrounding antecedent = context;
  bool has_antecedent = has_context;
  std::vector<NpGrounding> previous;  // the objects of the clause before
  bool last_was_topic = false;
  for (const ParsedClause& pc : parsed->clauses) {
    if (pc.readings.front().negated) continue;
    std::vector<ClauseResult> results;
    for (const Clause& reading : pc.readings) {
      results.push_back(PlanClause(reading, grounder, has_antecedent ? &antecedent : nullptr,
                                   previous, excluded));
    }
    ClauseResult r = ChooseReading(results, pc.text);
    for (PlanStep& s : r.steps) {
      // "stop, stop, stop" is one stop.
      if (s.action == Action::kStop && !plan.steps.empty() &&
          plan.steps.back().action == Action::kStop) {
        continue;
      }
      plan.steps.push_back(s);
    }
    const bool topic = pc.readings.front().action == Action::kTopic;
    if (r.has_antecedent) {
      antecedent = r.antecedent;
      has_antecedent = true;
      // "first the red crate, then the engine crate, pick them up": topics in a row add up.
      if (topic && last_was_topic) {
        previous.insert(previous.end(), r.all.begin(), r.all.end());
      } else {
        previous = r.all;
      }
    }
    last_was_topic = topic;
  }
  if (plan.steps.empty()) {
    plan.status = plan.refused.empty() ? "not_understood" : "refused";
    plan.message = plan.refused.empty()
                       ? "nothing to do"
                       : "\"" + plan.refused.front() + "\" is negated; nothing else to do";
    return plan;
  }
  GroundingStatus worst = GroundingStatus::kOk;
  // A step naming nothing known after others that are grounded ("go to the ladder and then to
  // the truck"): the plan keeps what it grounded and asks about that step.
  const bool some_grounded = std::any_of(
      plan.steps.begin(), plan.steps.end(),
      [](const PlanStep& s) { return s.status == GroundingStatus::kOk && s.object.id != 0; });
  for (PlanStep& s : plan.steps) {
    if (some_grounded && s.status == GroundingStatus::kUnknown && s.question.empty() &&
        s.unresolved == "object" && !s.expression.empty()) {
      s.question = UnknownQuestion(s.expression, s.candidates,
                                   std::string("which object for ") + ActionName(s.action));
    }
  }
  for (const PlanStep& s : plan.steps) {
    worst = Worst(worst, s.status);
    if (s.status != GroundingStatus::kOk && plan.message.empty()) plan.message = s.message;
    if (s.status == GroundingStatus::kAmbiguous && plan.question.empty())
      plan.question = s.question;
  }
  // No ambiguity to ask about first: the question about the unknown part, if any.
  for (const PlanStep& s : plan.steps) {
    if (s.status == GroundingStatus::kUnknown && plan.question.empty()) plan.question = s.question;
  }
  plan.status = GroundingStatusName(worst);
  const PlanStep& last = plan.steps.back();
  if (worst == GroundingStatus::kOk && last.object.id != 0) plan.last_object_id = last.object.id;
  if (worst == GroundingStatus::kOk && last.object.id == 0) plan.last_object_id = context_object_id;
  return plan;
}

}  // namespace reacq::planner
