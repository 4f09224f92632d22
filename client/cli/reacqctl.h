// reacqctl: the command-line client of reacq-server (scripts depend on its shape):
//
//   reacqctl --server ADDR teach --image FILE --polygon "x1,y1 x2,y2 x3,y3 ..." --name NAME
//            [--camera ID]
//   reacqctl --server ADDR detect [--camera ID] FILE...
//   reacqctl --server ADDR list | get ID | query NAME | rename ID NEWNAME | delete ID | info
//
// Human-readable output by default; --json (before or after the command) prints JSON. A failed
// call exits non-zero and prints the server's message. As a library so that tests run it
// in-process against an in-process server.
#pragma once

#include <iosfwd>
#include <nlohmann/json.hpp>
#include <string>
#include <utility>
#include <vector>

#include "client/common/status.h"
#include "reacq/v1/reacq.pb.h"

namespace reacq::cli {

// Exit codes: those of every client program (client/common/status.h).
using client::kExitFailed;
using client::kExitOk;
using client::kExitUsage;

// Runs one command line (without the program name); output to `out`, errors to `err`.
int Run(const std::vector<std::string>& args, std::ostream& out, std::ostream& err);

std::string UsageText();

// "x1,y1 x2,y2 x3,y3" (also "x1 y1 x2 y2 ..." or all commas): at least 3 points. False with
// `error` set for anything else.
bool ParsePolygonArg(const std::string& text, std::vector<std::pair<double, double>>* points,
                     std::string* error);

// The JSON shapes are those of every client program: client/common/json.h.

// Human-readable lines.
std::string ObjectText(const v1::ObjectInfo& object);
// One line for one image's result: "FILE: box (id 1) confidence 0.53 view 1 polygon ...".
std::string DetectLine(const std::string& label, const v1::DetectResponse& response);

}  // namespace reacq::cli
