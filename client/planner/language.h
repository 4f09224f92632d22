// Parsing of a robot command in English into clauses, each a verb with its noun phrases:
//   "go to the generator and then pick up the tire pallet"
//       -> go_to [the generator]; pick_up [the tire pallet]
//   "pick up the crate next to the generator"
//       -> pick_up [crate | near: [generator]]
//   "bot, grab the pallet of tires, not the wood pallet"
//       -> pick_up [pallet of tires | except: [wood pallet]]
//   "don't go to the red truck, go to the blue truck"
//       -> (negated) go_to [red truck]; go_to [blue truck]
//   "put it on the truck"   -> put [it] -> [truck]
// Two stages. First a hand-written grammar: the command is cut into clauses at sequence words
// ("and then", "then", ", and", "after that", "and" before a verb); each clause loses its
// vocative and politeness ("bot,", "please", "could you", "thanks"), its negation is noted, and
// its verb is one of a list of templates; each argument is then parsed as a noun phrase (head
// with adjectives and "of" phrases; exclusions; a spatial relation with its own landmark noun
// phrase, recursively; pronouns). Then, for a clause no template reads, the Link Grammar parse
// (syntax.h, issue 34): the content verb after serial verbs and preambles ("go pick up X",
// "may I ask you to go to X"; never after a subject, a condition or a negation), verbless goals
// ("to the forklift", "back to X") and tours ("first X, then Y"), verbless questions ("laptop,
// where?"), noun phrases without a determiner ("wood pallet, grab it") and tone-only preambles
// ("excuse me, ..."). The parser is consulted only where the templates fail, so that every
// phrasing the corpora pinned keeps its reading. No gRPC here.
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "core/common/status.h"

namespace reacq::planner {

enum class Action { kPickUp, kGoTo, kWhereIs, kFind, kBring, kPut, kMove, kStop, kTopic };
// "pick_up", "go_to", "where_is", "find", "bring", "put", "move", "stop"; kTopic ("topic") is a
// noun phrase said before the clause that refers back to it ("the crate by the generator, pick
// it up").
const char* ActionName(Action action);

// A spatial relation between a target and a landmark, or of a target among its alternatives
// (kLeftmost, kRightmost: "the barrel on the left").
enum class Relation {
  kNone,
  kNear,  // next to, near, beside, by, close to
  kLeftOf,
  kRightOf,
  kInFrontOf,
  kBehind,
  kOn,     // on, on top of
  kUnder,  // under, below, beneath
  kLeftmost,
  kRightmost
};
const char* RelationName(Relation relation);  // "near", "left_of", ..., "" for kNone

struct NounPhrase {
  std::string text;         // the head with its adjectives and "of" phrases ("the pallet of tires")
  bool pronoun = false;     // "it", "that one", "the same one"
  bool plural = false;      // "them", "those", "both of them": every object of the clause before
  bool empty_head = false;  // no naming word: "the one next to ...", "the thing on the left"
  Relation relation = Relation::kNone;
  bool relation_negated = false;         // "the crate that is not next to the generator"
  bool superlative = false;              // "the crate closest to ...": the nearest, however far
  bool superlative_far = false;          // "the pallet furthest from ...": the farthest
  std::string relation_words;            // as said: "next to", "to the left of"
  std::vector<NounPhrase> landmark;      // 0 or 1: the relation's landmark
  std::vector<NounPhrase> excluded;      // "not the engine crate", "other than the red one"
  std::vector<NounPhrase> alternatives;  // "the generator or the washing machine": one of them
                                         // "the left door": the words with the side adjective, for
                                         // names that hold it ("left door").
  std::string text_with_side;
  std::string unsupported;  // a relation the planner does not ground ("between"): never ok

  std::string Describe() const;  // a bracketed form, for tests and --explain
};

struct Clause {
  Action action = Action::kFind;
  std::string verb;      // the words that named the action ("pick up", "fetch")
  bool negated = false;  // "don't ...", "do not ...", "not ..."
  // The objects acted on ("the tire pallet and the spare tire" gives two); none for stop.
  std::vector<NounPhrase> objects;
  // put (always), bring/move (optional): where the object goes.
  std::vector<NounPhrase> destination;  // 0 or 1
  std::string destination_words;        // the preposition said: "on", "next to", "to"
  std::string Describe() const;
};

// A clause as said may have several readings: "put the crate next to the generator on the
// truck" is [crate] -> [generator on the truck] or [crate next to generator] -> [truck]. The
// planner grounds each and acts only when they agree.
struct ParsedClause {
  std::string text;              // the words of the clause
  std::vector<Clause> readings;  // at least one
};

struct ParsedCommand {
  std::vector<ParsedClause> clauses;  // in the order they are to be done
};

// Longer commands are refused (INVALID_ARGUMENT), so that parsing stays bounded.
constexpr size_t kMaxCommandChars = 1000;
constexpr size_t kMaxCommandWords = 80;

// Errors: INVALID_ARGUMENT when no clause has a recognised action (the message lists the
// phrasings understood) or a clause names no object ("pick up the").
StatusOr<ParsedCommand> ParseCommand(std::string_view text);

// Parses a noun phrase on its own ("the crate next to the generator, not the red one").
NounPhrase ParseNounPhrase(std::string_view text);

// The phrasings ParseCommand understands, for --help ("pick up X", "put X on Y", ...).
std::vector<std::string> SupportedPhrasings();

}  // namespace reacq::planner
