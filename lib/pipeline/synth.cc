#include "pipeline/synth.h"

#include <tbb/parallel_for.h>

#include <chrono>
#include <cstdio>
#include <opencv2/imgcodecs.hpp>
#include <sstream>

#include "camera/sdk_model.h"
#include "core/error.h"
#include "core/files.h"
#include "core/log.h"
#include "core/progress.h"
#include "image/png_io.h"
#include "synth/ground_truth_writer.h"
#include "synth/robotcar_writer.h"
#include "synth/scene.h"

namespace bipm {
namespace {

double Since(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

std::string Fixed(double value, int digits) {
  char buffer[64];
  std::snprintf(buffer, sizeof(buffer), "%.*f", digits, value);
  return buffer;
}

}  // namespace

SynthReport RunSynth(const SynthOptions& options, const fs::path& out_dir) {
  const auto start = std::chrono::steady_clock::now();
  options.Validate();
  const SynthScene scene(options);
  for (const char* dir : {"stereo/centre", "vo", "gps", "models", "extrinsics", "gt/objects"}) {
    CreateDirectories(out_dir / dir);
  }
  if (options.gt.rgb) CreateDirectories(out_dir / "gt" / "rgb");
  WriteFileAtomic(out_dir / "synth.yaml", SynthOptionsToYaml(scene.options()));
  WriteSdkModelFiles(out_dir / "models", SdkModelNameForCamera("stereo/centre"), scene.camera());
  WriteExtrinsicsFile(out_dir / "extrinsics" / "stereo.txt", {0, 0, 0, 0, 0, 0});
  WriteExtrinsicsFile(out_dir / "extrinsics" / "ins.txt", options.geo.ins_extrinsics);
  WriteTimestampsFile(out_dir / "stereo.timestamps", scene.timestamps(),
                      options.drive.chunk_frames);
  WriteVoCsv(out_dir / "vo" / "vo.csv", scene);
  WriteInsCsv(out_dir / "gps" / "ins.csv", scene);
  WriteGpsCsv(out_dir / "gps" / "gps.csv", scene);
  WriteGroundTruthFiles(scene, out_dir / "gt");
  LogInfo("synth: world and ground truth written in ", Fixed(Since(start), 1), " s; rendering ",
          scene.frame_count(), " frames of ", options.camera.width, "x", options.camera.height);

  const auto render_start = std::chrono::steady_clock::now();
  ProgressBar progress("synth", static_cast<int64_t>(scene.frame_count()));
  tbb::parallel_for(size_t{0}, scene.frame_count(), [&](size_t i) {
    RenderedFrame frame;
    scene.RenderFrame(i, &frame, false, options.gt.rgb);
    const std::string name = std::to_string(scene.timestamps()[i]) + ".png";
    WritePngAtomic(out_dir / "stereo" / "centre" / name, frame.mosaic);
    WritePngAtomic(out_dir / "gt" / "objects" / name, frame.object_mask);
    if (options.gt.rgb) WritePngAtomic(out_dir / "gt" / "rgb" / name, frame.clean_bgr);
    progress.Advance();
  });
  progress.Finish();
  SynthReport report;
  report.frames = static_cast<int>(scene.frame_count());
  report.render_seconds = Since(render_start);
  report.seconds = Since(start);
  report.frames_per_second = report.frames / std::max(report.render_seconds, 1e-9);
  LogInfo("synth: ", report.frames, " frames in ", Fixed(report.seconds, 1), " s (",
          Fixed(report.frames_per_second, 2), " frames/s rendering) -> ", out_dir.string());
  return report;
}

SynthReport BenchmarkSynth(const SynthOptions& options, int frames) {
  BIPM_CHECK(frames >= 1, "synth bench: frames must be >= 1");
  SynthOptions o = options;
  o.drive.frames = std::max(o.drive.frames, frames);
  const auto start = std::chrono::steady_clock::now();
  const SynthScene scene(o);
  RenderedFrame warm;
  scene.RenderFrame(0, &warm);  // builds the ray table
  const auto render_start = std::chrono::steady_clock::now();
  // Frames spread over the drive so that every phase is measured.
  tbb::parallel_for(0, frames, [&](int k) {
    RenderedFrame frame;
    scene.RenderFrame(static_cast<size_t>(k) * (scene.frame_count() - 1) / std::max(frames - 1, 1),
                      &frame);
    EncodePng(frame.mosaic);  // the encoding is part of the rendering cost
  });
  SynthReport report;
  report.frames = frames;
  report.render_seconds = Since(render_start);
  report.seconds = Since(start);
  report.frames_per_second = frames / std::max(report.render_seconds, 1e-9);
  return report;
}

}  // namespace bipm
