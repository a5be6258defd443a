// `bipm eval`: runs the exported IST generator over a dataset split and
// writes paired images, metrics (CSV/JSON) and a self-contained HTML report.
#include <iostream>

#include "command.h"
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
  auto model = std::make_shared<std::string>();
  auto dataset = std::make_shared<std::string>();
  auto out = std::make_shared<std::string>();
  command->add_option("--model", *model, "exported generator MODEL.onnx")->required();
  command->add_option("--dataset", *dataset, "dataset root (with dataset.yaml)")->required();
  command->add_option("--split", options->split, "split to evaluate")->capture_default_str();
  command->add_option("--out", *out, "output directory")->required();
  command->add_option("--max-pairs", options->max_pairs, "evaluate at most N pairs (0 = all)")
      ->capture_default_str();
  command->add_option("--bands", options->bands, "distance bands")->capture_default_str();
  command
      ->add_option("--paint-threshold", options->paint_threshold,
                   "marking detector: minimum grey level")
      ->capture_default_str();
  command
      ->add_option("--paint-contrast", options->paint_contrast,
                   "marking detector: minimum grey level above the 31x31 local mean")
      ->capture_default_str();
  command
      ->add_option("--report-images", options->report_images, "pairs shown inline in report.html")
      ->capture_default_str();
  command->add_option("--tokens", options->pipeline_tokens, "pairs in flight in the pipeline")
      ->capture_default_str();
  AddShardOption(command, &options->shard);
  return {command, [=] {
            options->model = *model;
            options->dataset = *dataset;
            options->out = *out;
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
