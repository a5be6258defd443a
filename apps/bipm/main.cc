#include <algorithm>
#include <iostream>

#include "command.h"
#include "core/error.h"
#include "core/log.h"
#include "core/parallel.h"

namespace bipm::app {

namespace {

// The command table: name and maker, in the order `bipm --help` lists them
// (the pipeline's order). The name is checked against what the maker adds.
struct CommandEntry {
  const char* name;
  CommandMaker make;
};
constexpr CommandEntry kCommands[] = {
    {"synth", MakeSynth},       {"synth-gt", MakeSynthGt},    {"info", MakeInfo},
    {"manifest", MakeManifest}, {"calibrate", MakeCalibrate}, {"ipm", MakeIpm},
    {"demosaic", MakeDemosaic}, {"pairs", MakePairs},         {"merge", MakeMerge},
    {"eval", MakeEval},         {"bench", MakeBench},         {"version", MakeVersion},
};

}  // namespace

std::vector<Command> MakeCommands(CLI::App& app) {
  std::vector<Command> commands;
  for (const CommandEntry& entry : kCommands) {
    commands.push_back(entry.make(app));
    if (commands.back().app->get_name() != entry.name) {
      throw Error(
          Concat("command table: '", entry.name, "' made '", commands.back().app->get_name(), "'"));
    }
  }
  return commands;
}

void SetExample(CLI::App* command, const std::string& example) {
  command->footer("Example:\n  " + example);
}

void AddShardOption(CLI::App* command, ShardSpec* shard) {
  command->add_option_function<std::string>(
      "--shard",
      [shard](const std::string& text) {
        try {
          *shard = ParseShard(text);
        } catch (const Error& e) {
          throw CLI::ValidationError("--shard", e.what());
        }
      },
      "Do only block K of N of the work list (K 0-based, e.g. $SLURM_ARRAY_TASK_ID/"
      "$SLURM_ARRAY_TASK_COUNT); then `bipm merge` the output. See docs/cluster.md");
}

}  // namespace bipm::app

int main(int argc, char** argv) {
  CLI::App app{
      "bipm: Boosted IPM dataset toolchain. Turns Oxford RobotCar logs into bird's-eye-view\n"
      "training pairs (stitched labels from future frames) and evaluates BEV generators."};
  app.require_subcommand(1);
  // Lets global options (--threads, --log-level) follow the subcommand too.
  app.fallthrough();
  int threads = 0;
  std::string log_level = "info";
  app.add_option("--threads", threads, "Worker threads (0 = all cores)")
      ->check(CLI::NonNegativeNumber);
  app.add_option("--log-level", log_level, "debug|info|warning|error|quiet");
  app.set_version_flag("--version", "bipm 0.1.0");
  app.footer("Run 'bipm <command> --help' for a command's options and an example.");

  const std::vector<bipm::app::Command> commands = bipm::app::MakeCommands(app);

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  try {
    bipm::SetLogLevel(bipm::ParseLogLevel(log_level));
    bipm::SetThreadCount(threads);
    for (const auto& command : commands) {
      if (command.app->parsed()) command.run();
    }
  } catch (const bipm::Error& e) {
    std::cerr << "bipm: error: " << e.what() << "\n";
    return 1;
  } catch (const std::exception& e) {
    std::cerr << "bipm: error: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
