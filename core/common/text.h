// Small text helpers every layer uses: names, configuration lines, flags.
#pragma once

#include <string>
#include <string_view>

namespace reacq {

// `s` without leading and trailing spaces, tabs, carriage returns and newlines.
std::string Trim(std::string_view s);
// ASCII lower case (names compare case-insensitively).
std::string Lower(std::string_view s);
// Edit distance: insertions, deletions and substitutions cost 1; with `transpositions`, swapping
// two adjacent characters costs 1 too (the optimal-string-alignment distance, for typing slips).
int EditDistance(std::string_view a, std::string_view b, bool transpositions = false);

}  // namespace reacq
