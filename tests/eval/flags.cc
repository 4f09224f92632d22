#include "tests/eval/flags.h"

#include <algorithm>
#include <set>
#include <sstream>

#include "core/common/flags.h"
#include "core/common/numbers.h"
#include "core/common/text.h"

namespace reacq::eval {
namespace {

std::string Normalize(std::string name) {
  std::replace(name.begin(), name.end(), '-', '_');
  return name;
}

std::vector<std::string> Split(const std::string& s, char sep) {
  std::vector<std::string> out;
  std::string cur;
  std::istringstream in(s);
  while (std::getline(in, cur, sep)) out.push_back(cur);
  if (!s.empty() && s.back() == sep) out.push_back("");
  return out;
}

const std::vector<std::string>& ToolFlags() {
  static const std::vector<std::string> kFlags = {
      "method", "stride",    "max_frames",  "out",   "preset",    "jobs",
      "strip",  "no_report", "no_progress", "revisit", "check", "log_level", "help",
      "site",   "distractors", "distractor_seed", "distractor_pool", "check_set",
      "tre",    "reverse",   "sre",       "scale"};
  return kFlags;
}

std::vector<std::string> EngineFlagNames() {
  std::vector<std::string> names;
  for (const OptionInfo& info : DescribeOptions()) names.push_back(Normalize(info.name));
  return names;
}

std::string Suggest(const std::string& name) {
  std::vector<std::pair<size_t, std::string>> scored;
  std::vector<std::string> all = ToolFlags();
  for (const std::string& n : EngineFlagNames()) all.push_back(n);
  for (const std::string& n : all) {
    size_t d = static_cast<size_t>(EditDistance(name, n));
    if (n.find(name) != std::string::npos || name.find(n) != std::string::npos)
      d = std::min(d, size_t{2});
    scored.push_back({d, n});
  }
  std::sort(scored.begin(), scored.end());
  std::string out;
  for (size_t i = 0; i < scored.size() && i < 3; ++i) {
    if (scored[i].first > std::max<size_t>(3, name.size() / 2)) break;
    out += (out.empty() ? "" : ", ") + std::string("--") + scored[i].second;
  }
  return out.empty() ? "" : " (did you mean " + out + "?)";
}

// "reacq+s_min=0.85+preset=paper" -> kind, overrides.
Status ParseMethodItem(const std::string& item, std::string* kind,
                       std::vector<std::pair<std::string, std::string>>* overrides) {
  const std::vector<std::string> parts = Split(item, '+');
  *kind = parts.empty() ? "" : parts[0];
  const auto& known = KnownMethods();
  if (std::find(known.begin(), known.end(), *kind) == known.end()) {
    std::string list;
    for (const std::string& k : known) list += (list.empty() ? "" : ", ") + k;
    return InvalidArgument("--method: unknown method '" + *kind + "' (known: " + list + ")");
  }
  for (size_t i = 1; i < parts.size(); ++i) {
    const size_t eq = parts[i].find('=');
    if (eq == std::string::npos || eq == 0) {
      return InvalidArgument("--method " + item + ": '" + parts[i] +
                             "' is not OPTION=VALUE (a per-method override)");
    }
    overrides->push_back({Normalize(parts[i].substr(0, eq)), parts[i].substr(eq + 1)});
  }
  return Status::Ok();
}

Status ApplyOverrides(EngineOptions* options,
                      const std::vector<std::pair<std::string, std::string>>& overrides,
                      const std::string& context) {
  for (const auto& [name, value] : overrides) {
    if (name == "preset") continue;
    const Status s = SetOption(options, name, value);
    if (!s.ok()) {
      return InvalidArgument(context + "--" + name + " " + value + ": " + s.message() +
                             Suggest(name));
    }
  }
  return Status::Ok();
}

}  // namespace

StatusOr<EvalConfig> ParseFlags(const std::vector<std::string>& args) {
  EvalConfig config;
  for (const std::string& a : args)
    config.command_line += (config.command_line.empty() ? "" : " ") + a;
  std::string method_list = "reacq";
  std::string stride_list = "1";

  // The command line through the programs' one flags layer (core/common/flags.h, CLI11): every
  // flag as --name-with-dashes and --name_with_underscores, "--flag V" or "--flag=V"; the tool's
  // own flags, then one flag per engine option (DescribeOptions), kept as text and set, in the
  // order given, after the preset (SetOption checks each value).
  flags::Parser parser("reacq-eval", "");
  CLI::App& app = parser.app();
  // "max_frames" -> "--max-frames,--max_frames": the first is the name messages use (the tool's
  // flags are documented with dashes, the engine options with their own names).
  auto names = [](const std::string& name, bool dashes_first = true) {
    std::string dashed = name;
    std::replace(dashed.begin(), dashed.end(), '_', '-');
    if (dashed == name) return "--" + name;
    return dashes_first ? "--" + dashed + ",--" + name : "--" + name + ",--" + dashed;
  };
  app.add_option(names("method"), method_list);
  app.add_option(names("stride"), stride_list);
  app.add_option(names("max_frames"), config.max_frames)->check(flags::IntAtLeast(0));
  app.add_option(names("out"), config.out_dir)->check(flags::NonEmpty());
  app.add_option(names("preset"), config.preset);
  app.add_option(names("jobs"), config.jobs)->check(flags::IntInRange(1, 256));
  app.add_option(names("strip"), config.strip_frames)->check(flags::IntInRange(0, 200));
  app.add_flag(names("no_report"), [&config](int64_t) { config.write_report = false; });
  app.add_flag(names("no_progress"), [&config](int64_t) { config.progress = false; });
  app.add_flag(names("revisit"), config.revisit);
  app.add_option(names("tre"), config.tre)->check(flags::IntInRange(1, 20));
  app.add_flag(names("reverse"), config.reverse);
  app.add_flag(names("sre"), config.sre);
  app.add_option(names("scale"), config.scales)
      ->delimiter(',')
      ->check(CLI::Range(0.1, 4.0))
      ->expected(1)
      ->allow_extra_args(false)
      ->multi_option_policy(CLI::MultiOptionPolicy::TakeAll);
  app.add_flag(names("site"), config.site);
  app.add_option(names("distractors"), config.distractors)->check(flags::IntInRange(0, 100000));
  app.add_option(names("distractor_seed"), config.distractor_seed)
      ->check(flags::IntAtLeast(0));
  // One value per occurrence (A or A,B), repeatable; "--distractor-pool A B --out ..." (every
  // following argument up to the next flag) is rewritten into that form below.
  app.add_option(names("distractor_pool"), config.distractor_pool)
      ->delimiter(',')
      ->expected(1)
      ->allow_extra_args(false)
      ->multi_option_policy(CLI::MultiOptionPolicy::TakeAll);
  app.add_option(names("log_level"), config.log_level)
      ->check(CLI::IsMember({"trace", "debug", "info", "warn", "error", "off"}));
  app.add_option(names("check"), config.check_file);
  app.add_option(names("check_set"), config.check_set)->check(flags::NonEmpty());
  std::vector<std::pair<CLI::Option*, std::string>> engine_flags;
  for (const OptionInfo& info : DescribeOptions()) {
    const std::string name = Normalize(info.name);
    CLI::Option* option = app.add_option(names(name, /*dashes_first=*/false));
    option->type_size(1)->expected(1)->multi_option_policy(CLI::MultiOptionPolicy::TakeLast);
    engine_flags.emplace_back(option, name);
  }
  app.add_option("SEQ_DIR", config.sequence_dirs);

  std::vector<std::string> rest;
  for (size_t i = args.empty() ? 0 : 1; i < args.size(); ++i) {
    if (args[i] == "--") {
      rest.insert(rest.end(), args.begin() + static_cast<std::ptrdiff_t>(i), args.end());
      break;
    }
    if (args[i] != "--distractor-pool" && args[i] != "--distractor_pool") {
      rest.push_back(args[i]);
      continue;
    }
    size_t taken = 0;
    while (i + 1 < args.size() && args[i + 1].rfind("-", 0) != 0) {
      rest.push_back("--distractor-pool=" + args[++i]);
      ++taken;
    }
    if (taken == 0) rest.push_back(args[i]);  // CLI11 then says it needs a value
  }
  const std::string problem = parser.ParseQuietly(rest);
  if (parser.help()) {
    config.help = true;
    return config;
  }
  if (!problem.empty()) {
    // "unknown argument '--s_mni'": with the closest names.
    const std::string unknown = "unknown argument '--";
    if (problem.rfind(unknown, 0) == 0) {
      const std::string name = Normalize(problem.substr(unknown.size(), problem.size() -
                                                                            unknown.size() - 1));
      return InvalidArgument(problem + Suggest(name) +
                             "; --help lists the flags and every engine option");
    }
    return InvalidArgument(problem);
  }
  // Engine options in the order given (the last value of one given twice).
  std::set<const CLI::Option*> seen;
  for (const CLI::Option* option : app.parse_order()) {
    if (!seen.insert(option).second) continue;
    for (const auto& [engine_option, name] : engine_flags) {
      if (engine_option == option) config.overrides.push_back({name, option->results().back()});
    }
  }

  // Strides.
  config.strides.clear();
  for (const std::string& s : Split(stride_list, ',')) {
    int64_t k = 0;
    if (!ParseInt64(s, &k) || k < 1 || k > 1000000) {
      return InvalidArgument("--stride " + stride_list + ": '" + s +
                             "' is not an integer >= 1 (e.g. --stride 1,10)");
    }
    if (std::find(config.strides.begin(), config.strides.end(), k) == config.strides.end()) {
      config.strides.push_back(static_cast<int>(k));
    }
  }
  // Base options: the preset, then the flags.
  auto base = PresetOptions(config.preset);
  if (!base.ok())
    return InvalidArgument("--preset " + config.preset + ": " + base.status().message());

  // Methods, each with its own overrides.
  std::set<std::string> labels;
  for (const std::string& item : Split(method_list, ',')) {
    if (item.empty()) return InvalidArgument("--method " + method_list + ": empty method name");
    MethodSpec spec;
    REACQ_RETURN_IF_ERROR(ParseMethodItem(item, &spec.kind, &spec.overrides));
    const std::string why = MethodUnavailableReason(spec.kind);
    if (!why.empty())
      return FailedPrecondition("--method " + spec.kind + " is unavailable: " + why);
    spec.label = item;
    std::replace(spec.label.begin(), spec.label.end(), '/', '_');
    if (!labels.insert(spec.label).second) {
      return InvalidArgument("--method " + method_list + ": '" + item + "' is given twice");
    }
    std::string preset = config.preset;
    for (const auto& [name, value] : spec.overrides) {
      if (name == "preset") preset = value;
    }
    auto options = PresetOptions(preset);
    if (!options.ok()) {
      return InvalidArgument("--method " + item + ": " + options.status().message());
    }
    spec.engine = *options;
    REACQ_RETURN_IF_ERROR(ApplyOverrides(&spec.engine, config.overrides, ""));
    REACQ_RETURN_IF_ERROR(ApplyOverrides(&spec.engine, spec.overrides, "--method " + item + ": "));
    if (!spec.is_engine() && !spec.overrides.empty()) {
      return InvalidArgument("--method " + item +
                             ": engine options apply to reacq and "
                             "single-view only");
    }
    if (spec.kind == "single-view") spec.engine.augmentation.enabled = false;
    if (spec.is_engine()) {
      const Status check = spec.engine.Check();
      if (!check.ok()) return InvalidArgument("--method " + item + ": " + check.message());
    }
    config.methods.push_back(std::move(spec));
  }
  if (!config.site && (!config.distractor_pool.empty())) {
    return InvalidArgument("--distractor-pool is part of the site protocol: add --site");
  }
  if (config.sequence_dirs.empty()) {
    return InvalidArgument("no sequence given: reacq-eval [flags] SEQ_DIR... (see --help)");
  }
  return config;
}

std::string HelpText() {
  std::ostringstream out;
  out << "reacq-eval: measure reacquisition on real image sequences (issue 3).\n\n"
         "usage: reacq-eval [flags] [--<engine option> VALUE ...] SEQ_DIR...\n\n"
         "  SEQ_DIR is a sequence folder (frames/, groundtruth.txt, teach.txt), or a folder of\n"
         "  them (e.g. ../shared/data/sequences: every sub-folder with a teach.txt).\n\n"
         "flags:\n"
         "  --method LIST     comma-separated methods (default reacq):\n";
  for (const std::string& kind : KnownMethods()) {
    const std::string why = MethodUnavailableReason(kind);
    std::string what;
    if (kind == "reacq") what = "the engine: multi-view, with augmentation";
    if (kind == "single-view") what = "the engine with augmentation off (paper's ablation)";
    if (kind == "sv-sift") what = "find-object-like SIFT + ratio 0.8 + RANSAC 600 it, 10 px";
    if (kind == "csrt") what = "OpenCV TrackerCSRT on the teach box";
    if (kind == "kcf") what = "OpenCV TrackerKCF on the teach box";
    if (kind == "tld") what = "OpenCV legacy TrackerTLD on the teach box";
    if (kind == "medianflow") what = "OpenCV legacy TrackerMedianFlow on the teach box";
    if (kind == "oracle") what = "reports the ground truth: a self-check, scores 1.0";
    out << "                      " << kind
        << std::string(kind.size() < 12 ? 12 - kind.size() : 1, ' ') << what
        << (why.empty() ? "" : " [UNAVAILABLE in this build]") << "\n";
  }
  out << "                    an engine method may carry its own options, joined by '+':\n"
         "                    --method reacq,reacq+s_min=0.85+t_d=8,reacq+preset=paper\n"
         "  --stride LIST     evaluate every K-th frame (teach, teach+K, ...); LIST e.g. 1,10\n"
         "                    runs both protocols (default 1)\n"
         "  --max-frames N    only frames 1..N of each sequence (default 0 = all)\n"
         "  --out DIR         output folder (default results): DIR/summary.json, DIR/report.html\n"
         "                    and the detections: DIR/<seq>.detections.csv for one method at one\n"
         "                    stride (without --site or --revisit), else\n"
         "                    DIR/<method>/stride<K>/<seq>.detections.csv\n"
         "  --preset NAME     engine options to start from: default | paper (Table 2)\n"
         "  --jobs N          run N (method, stride, sequence) runs in parallel threads (default "
         "1;\n"
         "                    with N > 1 OpenCV's own threads are set to 1)\n"
         "  --strip N         annotated frames per sequence in the report (default 8; 0 = none)\n"
         "  --revisit         after each engine method's pass at each stride, detect\n"
         "                    again on every 10th frame with the grown model, as from another\n"
         "                    camera after a cut (no tracks, no augmentation): method\n"
         "                    <label>@revisit (after stride 1) or <label>@revisit-s<K> (after\n"
         "                    stride K: the model grown at the robot's rate), stride 10,\n"
         "                    recall by scale bin in the outputs\n"
         "  --tre N           temporal robustness (OTB's TRE): teach at N starts spread over\n"
         "                    each sequence, from the ground truth there, and run forward from\n"
         "                    each; start 1 is teach.txt's (default 1). Each start is a sequence\n"
         "                    of its own, <seq>~f<k>, and the robustness table gives the mean\n"
         "                    and the worst start per sequence\n"
         "  --reverse         also play each sequence backward, from the same spread of starts\n"
         "                    over the reversed frames (<seq>~b<k>): a receding object\n"
         "                    approaches. Variant frames are numbered from their start\n"
         "  --sre             spatial robustness: also teach with the gesture shifted by 10% of\n"
         "                    its size left, right, up and down, and scaled 0.9 and 1.1\n"
         "                    (<seq>~sre-l, ~sre-r, ~sre-u, ~sre-d, ~sre-0.9, ~sre-1.1)\n"
         "  --scale LIST      also play each sequence with its frames resized by each factor\n"
         "                    (e.g. 0.5: the object as a camera twice as far sees it, a teach\n"
         "                    region of half the side): a sequence of its own, <seq>@x0.5,\n"
         "                    with every protocol's variants (not in --site)\n"
         "  --site            also the site protocol: for each engine method and stride, ONE\n"
         "                    database holds every listed sequence's object plus the\n"
         "                    distractors; the sequences are streamed in turn (each as its own\n"
         "                    camera, augmentation carrying over) and each is scored on its own\n"
         "                    object: method <label>@site, with cross-detections (detections\n"
         "                    of any other object, false by construction) and the exclusivity\n"
         "                    rule's decisions; on the loaded sequences only (not the\n"
         "                    --tre, --reverse or --sre variants, whose objects are the same)\n"
         "  --distractors N   distractor objects in the site database (default 100): random\n"
         "                    rectangles of the pool images, drawn again when too flat to teach\n"
         "  --distractor-seed S  the draw's seed (default 1): the same seed, the same database\n"
         "  --distractor-pool PATH...  images the distractors are cut from, never streamed: a\n"
         "                    sequence folder (every 10th frame), a folder of .jpg/.png or an\n"
         "                    image; takes the arguments up to the next flag, or A,B. Default:\n"
         "                    Debian's opencv-doc samples (scripts/install-deps.sh --site-pool).\n"
         "                    Pool images showing a streamed object are left out, and listed\n"
         "  --no-report       do not write report.html\n"
         "  --no-progress     no progress output on stderr\n"
         "  --log-level L     the engine's log: trace|debug|info|warn|error|off (default warn)\n"
         "  --check FILE      compare with thresholds (tests/eval/thresholds.json): exit 3 when\n"
         "                    a precision or recall is below its minimum\n"
         "  --check-set NAME  the array of FILE to check (default checks; the site ctest uses\n"
         "                    site_checks)\n"
         "  --help            this text\n\n"
         "engine options (--name VALUE, --name=VALUE; dashes or underscores; applied after\n"
         "--preset, to every engine method; default of the 'default' preset, [paper's value]):\n";
  const EngineOptions paper = EngineOptions::Paper();
  for (const OptionInfo& info : DescribeOptions()) {
    auto paper_value = GetOption(paper, info.name);
    std::string name = "  --" + info.name + " ";
    if (name.size() < 34) name += std::string(34 - name.size(), ' ');
    out << name << info.description << " (default " << info.default_value;
    if (paper_value.ok() && *paper_value != info.default_value)
      out << " [paper " << *paper_value << "]";
    out << ")\n";
  }
  out << "\nExit status: 0 ok; 1 the runs failed (a sequence that cannot be read, an unreadable\n"
         "frame, an engine error); 2 usage error (malformed command line); 3 a --check threshold\n"
         "was missed.\n";
  return out.str();
}

std::string RunDir(const EvalConfig& config, const std::string& method_label, int stride) {
  // --site and --revisit add runs of their own (<label>@site, <label>@revisit[-s<K>]): then every
  // run has its folder, or the one-object run's files would be overwritten.
  if (config.methods.size() == 1 && config.strides.size() == 1 && !config.revisit &&
      !config.site) {
    return config.out_dir;
  }
  return config.out_dir + "/" + method_label + "/stride" + std::to_string(stride);
}

}  // namespace reacq::eval
