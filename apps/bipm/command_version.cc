// `bipm version`: build facts a bug report needs.
#include <iostream>
#include <opencv2/core/version.hpp>

#include "command.h"

namespace bipm::app {
namespace {

Command RegisterVersion(CLI::App& parent) {
  CLI::App* command = parent.add_subcommand("version", "Print version and library versions");
  SetExample(command, "bipm version");
  return {command, [] { std::cout << "bipm 0.1.0\nOpenCV " << CV_VERSION << "\n"; }};
}

}  // namespace

Command MakeVersion(CLI::App& parent) { return RegisterVersion(parent); }
}  // namespace bipm::app
