// `bipm eval`: runs the exported IST generator over a dataset split and
// writes paired images, metrics (CSV/JSON) and a self-contained HTML report.
#include <iostream>

#include "command.h"
#include "option_cli.h"
#include "pipeline/eval.h"

namespace bipm::app {
namespace {

Command RegisterEval(CLI::App& parent) {
  CLI::App* command = parent.add_subcommand(
      "eval", "Evaluate a generator (ONNX) against the homography IPM and the stitched labels");
  SetExample(command,
             "bipm eval --model ist.onnx --dataset pairs/ --split test --out eval/\n"
             "  (ist.onnx from scripts/ist_gan/export_onnx.py; ist.onnx.yaml must be beside it)");
  auto options = std::make_shared<EvalOptions>();
  BindFields(command, options.get());
  AddShardOption(command, &options->shard);
  return {command, [=] {
            options->Validate();
            const EvalSummary summary = RunEval(*options);
            if (options->shard.enabled()) {
              std::cout << "eval shard " << options->shard.ToString() << ": evaluated "
                        << summary.pairs << " pairs; run `bipm merge " << options->out.string()
                        << "` after all shards\n";
              return;
            }
            std::cout << "evaluated " << summary.pairs << " pairs, " << summary.images_per_second
                      << " images/s; report: " << summary.report_html.string() << "\n";
          }};
}

}  // namespace

Command MakeEval(CLI::App& parent) { return RegisterEval(parent); }
}  // namespace bipm::app
