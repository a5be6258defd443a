// Subcommands. Each command_*.cc defines the Make* function(s) below: it adds
// its CLI11 subcommand and returns the action to run when it is chosen.
// main.cc's command table lists them in the order `bipm --help` shows.
// main() applies the global options (--threads, --log-level) first, then
// runs the action, which validates the options and calls one library
// function.
#pragma once

#include <CLI/CLI.hpp>
#include <functional>
#include <string>
#include <vector>

#include "core/shard.h"

namespace bipm::app {

struct Command {
  CLI::App* app;
  std::function<void()> run;
};
using CommandMaker = Command (*)(CLI::App& parent);

Command MakeInfo(CLI::App& parent);
Command MakeManifest(CLI::App& parent);
Command MakeSynth(CLI::App& parent);
Command MakeSynthGt(CLI::App& parent);
Command MakeIpm(CLI::App& parent);
Command MakeDemosaic(CLI::App& parent);
Command MakeCalibrate(CLI::App& parent);
Command MakePairs(CLI::App& parent);
Command MakeMerge(CLI::App& parent);
Command MakeEval(CLI::App& parent);
Command MakeBench(CLI::App& parent);
Command MakeVersion(CLI::App& parent);

// Adds the "Example:" footer every subcommand shows under --help.
void SetExample(CLI::App* command, const std::string& example);

// The one `--shard K/N` option of pairs, ipm and eval: parsed and validated by
// ParseShard (core/shard.h) into *shard.
void AddShardOption(CLI::App* command, ShardSpec* shard);

}  // namespace bipm::app
