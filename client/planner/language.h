// Parsing of a robot command in English into an action and its referring expressions:
//   "pick up the tire pallet"          -> pick_up,  object "the tire pallet"
//   "could you go to the generator?"   -> go_to,    object "the generator"
//   "where's the washing machine"      -> where_is, object "the washing machine"
//   "put it on the truck"              -> put,      object "it" (a pronoun), destination "the
//   truck" "bring the box to the forklift"    -> bring,    object "the box", destination "the
//   forklift"
// A small phrase grammar, not a general parser: a list of templates tried in order, after
// politeness ("please", "can you", "robot,") is stripped. No gRPC here.
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "core/common/status.h"

namespace reacq::planner {

enum class Action { kPickUp, kGoTo, kWhereIs, kFind, kBring, kPut };
// "pick_up", "go_to", "where_is", "find", "bring", "put".
const char* ActionName(Action action);

struct ParsedCommand {
  Action action = Action::kFind;
  std::string verb;  // the phrase that named the action, e.g. "pick up", "fetch"
  // The object acted on ("the tire pallet"); for put, the thing put, often just "it".
  std::string object;
  bool object_is_pronoun = false;  // "it", "that", "them", "this one"
  // put: where it goes (always present); bring: where to ("" = to the speaker).
  std::string destination;
  // The expression the plan is about: the destination for put, the object otherwise.
  const std::string& target() const { return action == Action::kPut ? destination : object; }
};

// Errors: INVALID_ARGUMENT when no action is recognised (the message lists the phrasings
// understood) or when the command names no object ("pick up the").
StatusOr<ParsedCommand> ParseCommand(std::string_view text);

// The phrasings ParseCommand understands, for --help ("pick up X", "put X on Y", ...).
std::vector<std::string> SupportedPhrasings();

}  // namespace reacq::planner
