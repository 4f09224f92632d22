// Number parsing for every program's flags, configuration and input files: the whole text must
// be the number (no leading space, no trailing text), finite, in range.
#pragma once

#include <cstdint>
#include <string>

namespace reacq {

// A finite decimal number ("1.5", "-2", "1e3"); false for "", "1x", "nan", "inf", overflow.
bool ParseDouble(const std::string& text, double* out);
// A base-10 integer ("42", "-7"); false for "", "4.2", "1e3", " 1", out of int64 range.
bool ParseInt64(const std::string& text, int64_t* out);

}  // namespace reacq
