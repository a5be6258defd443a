// `bipm synth`: render a synthetic RobotCar traversal with exact ground truth;
// `bipm synth-gt`: render the true BEV (or marking mask) of one of its frames.
#include <iostream>

#include "command.h"
#include "core/error.h"
#include "core/files.h"
#include "option_cli.h"
#include "pipeline/synth.h"
#include "pipeline/synth_gt.h"

namespace bipm::app {
namespace {

struct SynthCli {
  std::string out;
  std::string preset = "demo";
  std::string config;
  std::string traffic;
  std::string vo_error;
  int frames = 0, width = 0, height = 0, objects = -1, supersample = 0, bench = 0;
  int64_t seed = -1;
  bool night = false, slope = false, no_bonnet = false, no_markings = false, gt_rgb = false;
};

Command RegisterSynth(CLI::App& parent) {
  auto cli = std::make_shared<SynthCli>();
  CLI::App* c = parent.add_subcommand(
      "synth",
      "Render a synthetic RobotCar traversal (Bayer images, VO, INS/GPS, models) + ground truth");
  c->add_option("--out", cli->out, "Output traversal directory");
  c->add_option("--preset", cli->preset, "test|demo|night|dynamic (default demo)")
      ->check(CLI::IsMember({"test", "demo", "night", "dynamic"}));
  c->add_option("--config", cli->config,
                "Start from a synth.yaml (e.g. one written earlier) instead of a preset");
  c->add_option("--frames", cli->frames, "Number of frames (overrides the preset)")
      ->check(CLI::PositiveNumber);
  c->add_option("--width", cli->width, "Image width")->check(CLI::PositiveNumber);
  c->add_option("--height", cli->height, "Image height")->check(CLI::PositiveNumber);
  c->add_option("--seed", cli->seed, "Random seed")->check(CLI::NonNegativeNumber);
  c->add_option("--objects", cli->objects, "Number of moving objects")
      ->check(CLI::NonNegativeNumber);
  c->add_option("--traffic", cli->traffic,
                "story: the scripted moving objects; random: traffic drawn from --seed "
                "(--objects = expected number)")
      ->check(CLI::IsMember({"story", "random"}));
  c->add_option("--supersample", cli->supersample, "Rays per pixel along each axis")
      ->check(CLI::PositiveNumber);
  c->add_option(
       "--vo-error", cli->vo_error,
       "VO error of vo/vo.csv: exact|realistic|strong (default: the preset's; realistic for demo)")
      ->check(CLI::IsMember({"exact", "realistic", "strong"}));
  c->add_flag("--night", cli->night, "Night: dark scene lit by the headlights");
  c->add_flag("--slope", cli->slope, "Add a sloped road segment (planar IPM failure case)");
  c->add_flag("--no-bonnet", cli->no_bonnet, "Hide the ego bonnet");
  c->add_flag("--no-markings", cli->no_markings, "Bare road without painted markings");
  c->add_flag("--gt-rgb", cli->gt_rgb,
              "Also write gt/rgb/<ts>.png: the noise-free BGR image before mosaicing");
  c->add_option("--bench", cli->bench,
                "Only measure: render N frames in memory and print frames/second (nothing written)")
      ->check(CLI::PositiveNumber);
  SetExample(
      c, "bipm synth --out data/synth_demo --preset demo   (or --preset test for a 320x240 clip)");
  return {c, [cli] {
            SynthOptions o = cli->config.empty()
                                 ? SynthPreset(cli->preset)
                                 : SynthOptionsFromYaml(ReadFileToString(cli->config), cli->config);
            if (cli->frames) o.drive.frames = cli->frames;
            if (cli->width) o.camera.width = cli->width;
            if (cli->height) o.camera.height = cli->height;
            if (cli->seed >= 0) o.seed = static_cast<uint64_t>(cli->seed);
            if (cli->objects >= 0) o.objects.count = cli->objects;
            if (!cli->traffic.empty()) o.objects.traffic = cli->traffic;
            if (cli->supersample) o.camera.supersample = cli->supersample;
            if (cli->night) o.lighting.night = true;
            if (cli->slope) o.road.slope = true;
            if (cli->no_bonnet) o.bonnet.enabled = false;
            if (cli->no_markings) o.road.markings = false;
            if (cli->gt_rgb) o.gt.rgb = true;
            if (!cli->vo_error.empty()) SetVoErrorLevel(cli->vo_error, &o.vo);
            o.Validate();
            if (cli->bench) {
              const SynthReport r = BenchmarkSynth(o, cli->bench);
              std::cout << "synth bench: " << r.frames << " frames of " << o.camera.width << "x"
                        << o.camera.height << " (supersample " << o.camera.supersample << ") in "
                        << r.render_seconds << " s: " << r.frames_per_second << " frames/s\n";
              return;
            }
            if (cli->out.empty()) throw Error("synth: --out DIR is required (unless --bench)");
            RunSynth(o, cli->out);
          }};
}

Command RegisterSynthGt(CLI::App& parent) {
  auto options = std::make_shared<SynthGtImageOptions>();
  CLI::App* c =
      parent.add_subcommand("synth-gt", "Render the true BEV of a frame of a synthetic traversal");
  BindFields(c, options.get());
  SetExample(
      c, "bipm synth-gt data/synth_demo --frame 100 --out bev_100.png --grid 4 29.6 -6.4 6.4 0.05");
  return {c, [options] {
            const SynthGtImageSummary summary = RunSynthGtImage(*options);
            std::cout << "synth-gt: wrote " << options->out.string() << " (" << summary.cols << "x"
                      << summary.rows << ")\n";
          }};
}

}  // namespace

Command MakeSynth(CLI::App& parent) { return RegisterSynth(parent); }
Command MakeSynthGt(CLI::App& parent) { return RegisterSynthGt(parent); }
}  // namespace bipm::app
