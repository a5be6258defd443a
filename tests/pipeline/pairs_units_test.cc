// Unit tests of the pieces of the `bipm pairs` runner: the frame cache and the
// options (lib/pipeline/pairs.h).
#include <gtest/gtest.h>
#include <tbb/parallel_for.h>
#include <yaml-cpp/yaml.h>

#include <atomic>
#include <chrono>
#include <future>
#include <set>
#include <thread>

#include "core/error.h"
#include "core/files.h"
#include "pipeline/frame_cache.h"
#include "pipeline/pairs.h"
#include "robotcar/image.h"
#include "testing/option_fields_testing.h"
#include "testing/test_util.h"

namespace bipm {
namespace {

TEST(FrameCache, DecodesEachFrameOnceUnderConcurrency) {
  std::atomic<int> decodes{0};
  FrameCache<int> cache(100, [&](int64_t key) {
    ++decodes;
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
    return std::make_shared<const int>(static_cast<int>(key) * 10);
  });
  constexpr int kFrames = 20, kUsers = 8;
  for (int f = 0; f < kFrames; ++f) cache.AddUses(f, kUsers);
  tbb::parallel_for(0, kFrames * kUsers, [&](int k) {
    const int f = k % kFrames;
    EXPECT_EQ(*cache.Get(f), f * 10);
    cache.Release(f);
  });
  EXPECT_EQ(decodes.load(), kFrames);
  EXPECT_EQ(cache.stats().decodes, kFrames);
  EXPECT_EQ(cache.resident(), 0);  // all uses released: nothing kept
}

// Prefetch decodes what nobody else is decoding and returns at once where
// another thread is (a Get would wait for it): workers whose windows
// overlap decode side by side.
TEST(FrameCache, PrefetchSkipsAFrameAnotherThreadIsDecoding) {
  std::promise<void> started, go;
  std::shared_future<void> go_future = go.get_future().share();
  std::atomic<int> decodes{0};
  FrameCache<int> cache(10, [&](int64_t key) {
    ++decodes;
    if (key == 5) {
      started.set_value();
      go_future.wait();
    }
    return std::make_shared<const int>(static_cast<int>(key));
  });
  cache.AddUses(5, 2);
  cache.AddUses(6, 1);
  std::thread other([&] {
    cache.Get(5);
    cache.Release(5);
  });
  started.get_future().wait();  // the other thread is decoding frame 5
  auto prefetched = std::async(std::launch::async, [&] {
    cache.Prefetch(5);
    cache.Prefetch(6);
  });
  EXPECT_EQ(prefetched.wait_for(std::chrono::seconds(20)), std::future_status::ready);
  EXPECT_EQ(decodes.load(), 2);  // 5 by the other thread, 6 by the prefetch
  go.set_value();
  other.join();
  prefetched.wait();
  EXPECT_EQ(*cache.Get(5), 5);
  cache.Release(5);
  EXPECT_EQ(*cache.Get(6), 6);
  cache.Release(6);
  EXPECT_EQ(cache.stats().decodes, 2);
  EXPECT_EQ(cache.resident(), 0);
}

TEST(FrameCache, ReleasesAfterLastUseAndBoundsMemory) {
  int decodes = 0;
  FrameCache<int> cache(2, [&](int64_t key) {
    ++decodes;
    return std::make_shared<const int>(static_cast<int>(key));
  });
  cache.AddUses(1, 2);
  cache.Get(1);
  cache.Release(1);
  EXPECT_EQ(cache.resident(), 1);
  cache.Get(1);
  EXPECT_EQ(decodes, 1);
  cache.Release(1);
  EXPECT_EQ(cache.resident(), 0);
  // Capacity 2: a third resident frame pushes out the least recently used.
  for (int f = 10; f < 13; ++f) cache.AddUses(f, 1);
  cache.Get(10);
  cache.Get(11);
  cache.Get(12);
  EXPECT_LE(cache.resident(), 2);
  EXPECT_EQ(cache.stats().evictions, 1);
  EXPECT_EQ(cache.stats().peak_resident, 3);
}

TEST(PairsOptions, ValidateNamesTheOption) {
  PairsOptions options;
  options.traversals = {"t"};
  options.calibration = "c.yaml";
  options.out = "o";
  EXPECT_NO_THROW(options.Validate());
  auto expect_error = [&](PairsOptions o, const std::string& word) {
    try {
      o.Validate();
      ADD_FAILURE() << "no error for " << word;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(word), std::string::npos) << e.what();
    }
  };
  PairsOptions o = options;
  o.stride = 0;
  expect_error(o, "--stride");
  o = options;
  o.min_coverage = 1.5;
  expect_error(o, "--min-coverage");
  o = options;
  o.a_size[0] = 100;
  expect_error(o, "--a-size");
  o = options;
  o.splits = "train=0.9";
  expect_error(o, "--splits");
  o = options;
  o.calibration.clear();
  expect_error(o, "--calib");
  EXPECT_EQ(DefaultFrontSize(240), 112);
  EXPECT_EQ(DefaultFrontSize(1280), 640);
  // Hash input changes with the policy.
  o = options;
  o.stitch.policy = FusionPolicy::kLatest;
  EXPECT_NE(o.ItemDescribe(), options.ItemDescribe());
}

TEST(PairsOptions, EveryFieldDrivesTheHashExactlyWhenItAffectsOutputsAndRoundTripsThroughYaml) {
  PairsOptions base;
  base.traversals = {"t"};
  base.calibration = "c.yaml";
  base.out = "o";
  ASSERT_GT(testing::CountFields(base), 30);
  // --list and --root only go together (a cross-field rule of Validate).
  testing::ExpectEveryFieldDefinedOnce(base,
                                       {{"policy", "latest"},
                                        {"poses", "vo"},
                                        {"pose_model", "full"},
                                        {"outputs", "B,mask"},
                                        {"splits", "train=0.5,test=0.5"}},
                                       {"list_file", "root"});
  // The item hash and dataset.yaml are those field texts.
  EXPECT_EQ(base.ItemDescribe(), "pairs-v2;" + FieldsDescribe(base));
  EXPECT_EQ(base.ToYaml(), FieldsToYaml(base));
  // The fields the old hand-written lists missed are in.
  for (const char* k : {"mip_bias", "lens_margin", "robust_bin_seconds", "fusion_density_ratio"}) {
    EXPECT_NE(base.ToYaml().find(std::string(k) + ":"), std::string::npos) << k;
    EXPECT_NE(base.ItemDescribe().find(std::string(k) + "="), std::string::npos) << k;
  }
}

TEST(PairsOptions, RefinementFieldsAreHashedOnlyWhenTheViewsAreRefined) {
  PairsOptions o;
  o.traversals = {"t"};
  o.calibration = "c.yaml";
  o.out = "o";
  for (const char* poses : {"vo", "ins", "refined"}) {
    o.poses = poses;
    o.refine = PoseRefineOptions{};
    const std::string hash = o.ItemDescribe();
    o.refine.blur = 2.0;
    o.refine.chain = !o.refine.chain;
    ASSERT_NO_THROW(o.Validate()) << poses;
    EXPECT_EQ(o.ItemDescribe() != hash, o.poses == "refined") << poses;
    // Recorded in dataset.yaml either way.
    EXPECT_NE(o.ToYaml().find("blur: 2"), std::string::npos) << poses;
  }
  // Other fields still drive the hash under vo.
  o.poses = "vo";
  const std::string hash = o.ItemDescribe();
  o.min_coverage = 0.5;
  EXPECT_NE(o.ItemDescribe(), hash);
}

TEST(PairsOptions, OutputsParseNamesAndAreRecordedNotHashed) {
  EXPECT_EQ(ParsePairsOutputs("B,mask"), kOutputB | kOutputMask);
  EXPECT_EQ(ParsePairsOutputs("mask,B,mask"), kOutputB | kOutputMask);
  PairsOptions o;
  EXPECT_EQ(ParsePairsOutputs(o.outputs), (1u << kPairsOutputCount) - 1);  // default: all
  o.traversals = {"t"};
  o.calibration = "c.yaml";
  o.out = "o";
  const std::string hash = o.ItemDescribe();
  o.outputs = "B,mask";
  EXPECT_NO_THROW(o.Validate());
  EXPECT_EQ(o.ItemDescribe(), hash);
  EXPECT_NE(o.ToYaml().find("outputs: \"B,mask\""), std::string::npos) << o.ToYaml();
  for (const char* bad : {"B,labels", "", "B,,mask", "b"}) {
    o.outputs = bad;
    try {
      o.Validate();
      ADD_FAILURE() << "no error for '" << bad << "'";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("--outputs"), std::string::npos) << e.what();
    }
  }
}

TEST(PairsOptions, RangeErrorsNameTheFlag) {
  PairsOptions o;
  o.traversals = {"t"};
  o.calibration = "c.yaml";
  o.out = "o";
  o.sampling.mip_bias = 9;
  try {
    o.Validate();
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("--mip-bias must be in [-4, 4], got 9"), std::string::npos)
        << e.what();
  }
}

}  // namespace
}  // namespace bipm
