// The options structs of the stages (core/option_fields.h): every field is
// defined once, drives the describe text (what a digest covers) exactly when
// it changes outputs, is recorded in the YAML unless it only steers the run,
// and reads back from that YAML; Validate names the bad option.
#include <gtest/gtest.h>

#include <algorithm>
#include <string>
#include <vector>

#include "core/option_fields.h"
#include "pipeline/calibrate.h"
#include "pipeline/demosaic_frames.h"
#include "pipeline/eval.h"
#include "pipeline/ipm.h"
#include "pipeline/pairs_bench.h"
#include "pipeline/synth_gt.h"
#include "testing/option_fields_testing.h"

namespace bipm {
namespace {

using testing::ExpectError;
using testing::ExpectEveryFieldDefinedOnce;

IpmOptions ValidIpm() {
  IpmOptions o;
  o.traversal = "t";
  o.calibration = "c.yaml";
  o.out = "o";
  return o;
}

TEST(IpmOptions, EveryFieldDrivesTheDescribeTextExactlyWhenItAffectsOutputsAndRoundTrips) {
  ExpectEveryFieldDefinedOnce(ValidIpm(), {{"camera", "stereo/left"}});
  // ipm.yaml's options block is the field list; the sampling fields are in.
  const IpmOptions o = ValidIpm();
  EXPECT_EQ(o.ToYaml(), "options:\n" + FieldsToYaml(o));
  for (const char* key : {"traversal:", "overrides:", "every:", "anti_alias:", "lens_margin:"})
    EXPECT_NE(o.ToYaml().find(key), std::string::npos) << key;
  EXPECT_EQ(o.ToYaml().find("out:"), std::string::npos);
  EXPECT_EQ(o.ToYaml().find("progress:"), std::string::npos);
}

TEST(IpmOptions, ValidateNamesTheOption) {
  const IpmOptions base = ValidIpm();
  IpmOptions o = base;
  o.every = 0;
  ExpectError(o, "--every");
  o = base;
  o.calibration.clear();
  ExpectError(o, "--calib is required");
  o = base;
  o.start = 10;
  o.end = 5;
  ExpectError(o, "--end");
  o = base;
  o.sampling.max_levels = 0;
  ExpectError(o, "ipm: --max-levels");
  o = base;
  o.out.clear();
  ExpectError(o, "--out");
  o.print_only = true;  // the homography alone needs no output
  EXPECT_NO_THROW(o.Validate());
}

DemosaicFramesOptions ValidDemosaic() {
  DemosaicFramesOptions o;
  o.traversal = "t";
  o.calibration = "c.yaml";
  return o;
}

TEST(DemosaicFramesOptions, EveryFieldDrivesTheDescribeTextExactlyWhenItAffectsOutputs) {
  ExpectEveryFieldDefinedOnce(ValidDemosaic(), {{"method", "vng"}});
}

TEST(DemosaicFramesOptions, ValidateNamesTheOption) {
  const DemosaicFramesOptions base = ValidDemosaic();
  DemosaicFramesOptions o = base;
  o.repeats = 0;
  ExpectError(o, "demosaic: --repeats");
  o = base;
  o.method = "nearest";
  ExpectError(o, "demosaic: --method");
  o = base;
  o.traversal.clear();
  ExpectError(o, "traversal is required");
  o = base;
  o.every = -1;
  ExpectError(o, "--every");
}

EvalOptions ValidEval() {
  EvalOptions o;
  o.model = "m.onnx";
  o.dataset = "d";
  o.out = "o";
  return o;
}

TEST(EvalOptions, EveryFieldDrivesTheDigestExactlyWhenItAffectsOutputsAndRoundTrips) {
  ExpectEveryFieldDefinedOnce(ValidEval(), {{"split", "train"}});
  // summary.json's options: the recorded fields, read back as YAML (JSON is YAML).
  EvalOptions o = ValidEval();
  o.model = "a \"quoted\" path";
  o.pipeline_tokens = 7;
  const std::string json = FieldsToJson(o);
  EXPECT_EQ(json.find("\"out\""), std::string::npos) << json;
  EXPECT_NE(json.find("\"pipeline_tokens\": 7"), std::string::npos) << json;
  EvalOptions back;
  FieldsFromYaml(YAML::Load(json), &back);
  EXPECT_EQ(FieldsToJson(back), json);
  EXPECT_EQ(back.model, o.model);
}

TEST(EvalOptions, ValidateNamesTheOption) {
  const EvalOptions base = ValidEval();
  EvalOptions o = base;
  o.bands = 0;
  ExpectError(o, "eval: --bands");
  o = base;
  o.split = "../x";
  ExpectError(o, "--split");
  o = base;
  o.pipeline_tokens = 65;
  ExpectError(o, "--tokens");
  o = base;
  o.model.clear();
  ExpectError(o, "--model is required");
}

CalibrateOptions ValidCalibrate() {
  CalibrateOptions o;
  o.traversal = "t";
  o.calibration = "c.yaml";
  o.output = "o.yaml";
  return o;
}

TEST(CalibrateOptions, EveryFieldDrivesTheDescribeTextExactlyWhenItAffectsOutputsAndRoundTrips) {
  // These three break an order with another field (min <= target <= max, min < max forward).
  ExpectEveryFieldDefinedOnce(ValidCalibrate(), {{"loss", "huber"}},
                              {"min_baseline", "target_baseline", "min_forward"});
  // The report's options block is the field list (photometric fields included).
  const CalibrateOptions o = ValidCalibrate();
  const std::string report = CalibrateReportYaml(o, CalibrateResult());
  const std::string block = "options:\n" + FieldsToYaml(o);
  EXPECT_EQ(report.substr(report.size() - std::min(report.size(), block.size())), block);
  for (const char* key : {"max_rotation_deg:", "pyramid_levels:", "finest_level:", "min_pairs:"})
    EXPECT_NE(block.find(key), std::string::npos) << key;
  EXPECT_EQ(block.find("threads:"), std::string::npos) << block;
}

TEST(CalibrateOptions, ValidateNamesTheOption) {
  const CalibrateOptions base = ValidCalibrate();
  CalibrateOptions o = base;
  o.frames = 0;
  ExpectError(o, "calibrate: --frames");
  o = base;
  o.photometric.loss = "l2";
  ExpectError(o, "calibrate: --loss");
  o = base;
  o.photometric.max_pixels_per_pair = 5;
  ExpectError(o, "--max-pixels");
  o = base;
  o.min_baseline = 2.5;
  ExpectError(o, "min_baseline <= target_baseline");
  o = base;
  o.output = o.calibration;
  ExpectError(o, "--out must not overwrite");
  o = base;
  o.traversal.clear();
  ExpectError(o, "TRAVERSAL is required");
  o = base;
  o.pyramid_levels = 7;
  ExpectError(o, "--levels");
}

PairsBenchOptions ValidBench() {
  PairsBenchOptions o;
  o.traversal = "t";
  o.calibration = "c.yaml";
  o.work_dir = "w";
  return o;
}

TEST(PairsBenchOptions, EveryFieldDefinedOnceWithThePairsFieldsFromPairsOwnList) {
  ExpectEveryFieldDefinedOnce(ValidBench(),
                              {{"policy", "robust"}, {"outputs", "B,mask"}, {"poses", "refined"}});
  // The pairs fields bench binds are PairsOptions' own: its keys, flags and checks.
  PairsBenchOptions o = ValidBench();
  std::vector<std::string> keys;
  o.VisitFields([&](const auto& f) { keys.push_back(FieldFlag(f)); });
  EXPECT_EQ(keys, (std::vector<std::string>{"TRAVERSAL", "--calib", "--work-dir", "--bench-threads",
                                            "--policy", "--poses", "--stride", "--outputs"}));
  EXPECT_EQ(FieldsDescribe(o), "policy=latest;poses=\"vo\";");
  EXPECT_EQ(FieldsToYaml(o),
            "  threads: [1, 2]\n  policy: latest\n  poses: \"vo\"\n  stride: 1\n"
            "  outputs: \"A,B,ipm,mask,provenance,gt,gtmark,gtfree\"\n");
}

TEST(PairsBenchOptions, DefaultsAreTheTimedRunsOfTheBench) {
  const PairsBenchOptions o;
  EXPECT_EQ(o.pairs.stitch.policy, FusionPolicy::kLatest);  // pairs' own default is robust
  EXPECT_EQ(PairsOptions().stitch.policy, FusionPolicy::kRobust);
  EXPECT_FALSE(o.pairs.write_ground_truth);
  EXPECT_FALSE(o.pairs.progress);
  // The floors time the label builder; pairs' own default refines the poses.
  EXPECT_EQ(o.pairs.poses, "vo");
  EXPECT_EQ(PairsOptions().poses, "refined");
  EXPECT_EQ(o.threads, (std::vector<int>{1, 2}));
}

TEST(PairsBenchOptions, ValidateNamesTheOption) {
  const PairsBenchOptions base = ValidBench();
  PairsBenchOptions o = base;
  o.threads = {1, 0};
  ExpectError(o, "bench: --bench-threads: must be in [1, 1024], got 0");
  o.threads.clear();
  ExpectError(o, "--bench-threads: no thread count given");
  o = base;
  o.pairs.stride = 0;
  ExpectError(o, "bench: --stride");
  o = base;
  o.pairs.outputs = "label";
  ExpectError(o, "bench: --outputs");
  o = base;
  o.work_dir.clear();
  ExpectError(o, "--work-dir is required");
  o = base;
  o.traversal.clear();
  ExpectError(o, "TRAVERSAL is required");
}

SynthGtImageOptions ValidSynthGt() {
  SynthGtImageOptions o;
  o.traversal = "t";
  o.out = "bev.png";
  return o;
}

TEST(SynthGtImageOptions, EveryFieldIsDefinedOnceAndTheGridIsBevGrids) {
  ExpectEveryFieldDefinedOnce(ValidSynthGt(), {}, {"grid"});  // a mutated grid may be empty
  const SynthGtImageOptions o = ValidSynthGt();
  const BevGrid defaults;
  EXPECT_EQ(o.Grid().rows(), defaults.rows());
  EXPECT_EQ(o.Grid().cols(), defaults.cols());
  EXPECT_EQ(o.Grid().x_max, defaults.x_max);
  EXPECT_EQ(o.image(), SynthGtImageOptions::Image::kAlbedo);
  SynthGtImageOptions masks = o;
  masks.markings = true;
  EXPECT_EQ(masks.image(), SynthGtImageOptions::Image::kMarkings);
  masks.objects = true;  // objects before markings, as the flags always were
  EXPECT_EQ(masks.image(), SynthGtImageOptions::Image::kObjects);
}

TEST(SynthGtImageOptions, ValidateNamesTheOption) {
  const SynthGtImageOptions base = ValidSynthGt();
  SynthGtImageOptions o = base;
  o.supersample = 0;
  ExpectError(o, "synth-gt: --supersample");
  o = base;
  o.grid[1] = o.grid[0];  // an empty grid
  ExpectError(o, "synth-gt: --grid");
  o = base;
  o.out.clear();
  ExpectError(o, "--out is required");
  o = base;
  o.frame = -1;
  ExpectError(o, "--frame");
}

}  // namespace
}  // namespace bipm
