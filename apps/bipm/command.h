// Subcommand registry. Each command_*.cc defines one registrar that adds its
// CLI11 subcommand and returns the action to run when it is chosen. main()
// applies the global options (--threads, --log-level) first, then runs the
// action, which validates the options and calls one library function.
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
using CommandRegistrar = std::function<Command(CLI::App& parent)>;

// Called from static initialisers in each command file.
bool RegisterCommand(int order, CommandRegistrar registrar);
std::vector<std::pair<int, CommandRegistrar>>& Registry();

// Adds the "Example:" footer every subcommand shows under --help.
void SetExample(CLI::App* command, const std::string& example);

// The one `--shard K/N` option of pairs, ipm and eval: parsed and validated by
// ParseShard (core/shard.h) into *shard.
void AddShardOption(CLI::App* command, ShardSpec* shard);

}  // namespace bipm::app

#define BIPM_REGISTER_COMMAND(order, fn) \
  static const bool bipm_registered_##fn = ::bipm::app::RegisterCommand(order, fn)
