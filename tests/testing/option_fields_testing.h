// Test helpers for the options structs of the stages (core/option_fields.h):
// a walk over every field that checks it is defined once and drives the
// describe text, the YAML and its read-back by its role; and a check that
// Validate's message names the bad option.
#pragma once

#include <gtest/gtest.h>
#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <filesystem>
#include <map>
#include <set>
#include <string>
#include <type_traits>
#include <vector>

#include "core/error.h"
#include "core/option_fields.h"

namespace bipm::testing {

// A valid value different from the field's current one; text fields take
// `texts[key]` (names a check accepts).
template <typename T>
void Mutate(const OptionField<T>& f, const std::map<std::string, std::string>& texts) {
  T& v = *f.value;
  if constexpr (std::is_same_v<T, bool>) {
    v = !v;
  } else if constexpr (std::is_arithmetic_v<T>) {
    const double lo = f.has_range ? f.lo : 0.0, hi = f.has_range ? std::min(f.hi, 1e6) : 1e6;
    T candidate = static_cast<T>(lo + 0.37 * (hi - lo));
    if (candidate == v || (f.lo_open && !(static_cast<double>(candidate) > lo)))
      candidate = static_cast<T>(hi);
    v = candidate;
  } else if constexpr (std::is_same_v<T, std::string>) {
    const auto it = texts.find(f.key);
    ASSERT_NE(it, texts.end()) << "no valid text for " << f.key;
    ASSERT_NE(it->second, v) << f.key;
    v = it->second;
  } else if constexpr (std::is_enum_v<T>) {
    const auto it = texts.find(f.key);
    ASSERT_NE(it, texts.end()) << "no valid name for " << f.key;
    ASSERT_NE(EnumText<T>::Parse(it->second), v) << f.key;
    v = EnumText<T>::Parse(it->second);
  } else if constexpr (std::is_same_v<T, std::filesystem::path>) {
    v = "elsewhere";
  } else if constexpr (option_detail::IsArray<T>::value) {
    v.fill(16);  // a valid crop and front image size
  } else if constexpr (std::is_same_v<T, std::vector<int>>) {
    v.push_back(3);
  } else if constexpr (std::is_same_v<T, std::vector<std::filesystem::path>>) {
    v.push_back("elsewhere");
  } else {
    static_assert(std::is_same_v<T, std::vector<std::string>>, "a type Mutate lacks");
    v.push_back("road_plane.pitch=-0.05");
  }
}

template <typename Options>
int CountFields(Options o) {
  int n = 0;
  o.VisitFields([&](const auto&) { ++n; });
  return n;
}

// Walks every field of `base` (which must validate): each key once; a
// changed field changes FieldsDescribe exactly when it is kOutput and
// FieldsToYaml exactly when it is not kRun; the YAML reads back.
template <typename Options>
void ExpectEveryFieldDefinedOnce(const Options& base,
                                 const std::map<std::string, std::string>& texts,
                                 const std::set<std::string>& cross_field_keys = {}) {
  ASSERT_NO_THROW(base.Validate());
  const int n = CountFields(base);
  ASSERT_GT(n, 3);
  std::set<std::string> keys;
  int outputs = 0;
  for (int k = 0; k < n; ++k) {
    Options o = base;
    FieldRole role = FieldRole::kRun;
    std::string key;
    int index = 0;
    o.VisitFields([&](const auto& f) {
      if (index++ != k) return;
      Mutate(f, texts);
      role = f.role;
      key = f.key;
    });
    outputs += role == FieldRole::kOutput;
    EXPECT_TRUE(keys.insert(key).second) << "key defined twice: " << key;
    if (!cross_field_keys.count(key)) {
      EXPECT_NO_THROW(o.Validate()) << key;
    }
    EXPECT_EQ(FieldsDescribe(o) != FieldsDescribe(base), role == FieldRole::kOutput) << key;
    EXPECT_EQ(FieldsToYaml(o) != FieldsToYaml(base), role != FieldRole::kRun) << key;
    Options back;
    FieldsFromYaml(YAML::Load(FieldsToYaml(o)), &back);
    EXPECT_EQ(FieldsToYaml(back), FieldsToYaml(o)) << key;
    EXPECT_EQ(FieldsDescribe(back), FieldsDescribe(o)) << key;
  }
  EXPECT_GT(outputs, 0);
}

// Validate's message names `word` (the flag).
template <typename Options>
void ExpectError(const Options& o, const std::string& word) {
  try {
    o.Validate();
    ADD_FAILURE() << "no error for " << word;
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(word), std::string::npos) << e.what();
  }
}

}  // namespace bipm::testing
