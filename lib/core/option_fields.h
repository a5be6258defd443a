// One definition of a stage's options: each options struct lists its fields
// once, in a `VisitFields(V&& visit)` member template calling
// `visit(OptionField<T>{...})` per field. That one list drives
//  - validation (ValidateFields: the range or check of every field),
//  - the YAML written next to the outputs (FieldsToYaml) and read back
//    (FieldsFromYaml),
//  - the item hash (FieldsDescribe: every field whose role is kOutput, and no
//    other),
//  - the command line (apps/bipm/option_cli.h binds every field with a flag),
// so a new field is written down once and none of them can miss it.
#pragma once

#include <yaml-cpp/yaml.h>

#include <array>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <sstream>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "core/error.h"

namespace bipm {

enum class FieldRole {
  kOutput,  // changes the bytes of an output: hashed, in the YAML
  kRecord,  // recorded in the YAML but does not change an item (splits, stride, paths)
  kRun,     // how the run goes (progress, cache size, dry run): CLI only
};

// Text conversion of an enum field: specialise for each enum type used.
template <typename E>
struct EnumText;  // static std::string Name(E); static E Parse(const std::string&)

template <typename T>
struct OptionField {
  const char* key = "";  // YAML key; the CLI flag is --key with '_' -> '-'
  T* value = nullptr;
  const char* doc = "";  // one line: what it does (the default is added by the CLI)
  FieldRole role = FieldRole::kOutput;
  // Inclusive numeric range, checked by ValidateFields when has_range.
  bool has_range = false;
  double lo = 0.0, hi = 0.0;
  bool lo_open = false;  // (lo, hi] instead of [lo, hi]
  // CLI flag override: "" = derived from key; "-" = no flag; a name without
  // dashes = positional; for a bool defaulting to true, "--no-x" sets false.
  const char* flag = "";
  std::function<void(const T&)> check;  // extra validation; throws Error
  bool required = false;                // must not be empty (a path, text or list)
  // A list given as one word split at this character (--include a,b), and
  // written so by FieldsCommandLine; 0 = one value per flag (--set a --set b).
  char delimiter = 0;

  OptionField& Role(FieldRole r) {
    role = r;
    return *this;
  }
  OptionField& Range(double low, double high) {
    has_range = true;
    lo = low;
    hi = high;
    return *this;
  }
  OptionField& OpenRange(double low, double high) {
    Range(low, high);
    lo_open = true;
    return *this;
  }
  OptionField& Flag(const char* name) {
    flag = name;
    return *this;
  }
  OptionField& Check(std::function<void(const T&)> f) {
    check = std::move(f);
    return *this;
  }
  OptionField& Required() {
    required = true;
    return *this;
  }
  OptionField& Delimiter(char c) {
    delimiter = c;
    return *this;
  }
};

template <typename T>
OptionField<T> Field(const char* key, T& value, const char* doc) {
  OptionField<T> f;
  f.key = key;
  f.value = &value;
  f.doc = doc;
  return f;
}

// The CLI flag of a field ("" when it has none; positional names have no dashes).
template <typename T>
std::string FieldFlag(const OptionField<T>& f) {
  if (std::string(f.flag) == "-") return "";
  if (*f.flag) return f.flag;
  std::string flag = std::string("--") + f.key;
  for (char& c : flag)
    if (c == '_') c = '-';
  return flag;
}

namespace option_detail {

template <typename T>
struct IsArray : std::false_type {};
template <typename T, size_t N>
struct IsArray<std::array<T, N>> : std::true_type {};
template <typename T>
struct IsVector : std::false_type {};
template <typename T>
struct IsVector<std::vector<T>> : std::true_type {};
template <typename T, typename = void>
struct HasEmpty : std::false_type {};
template <typename T>
struct HasEmpty<T, std::void_t<decltype(std::declval<const T&>().empty())>> : std::true_type {};

// Shortest text that reads back to the same double.
inline std::string FormatDouble(double v) {
  char buffer[64];
  const auto result = std::to_chars(buffer, buffer + sizeof(buffer), v);
  return std::string(buffer, result.ptr);
}

inline std::string Quote(const std::string& s) {
  std::string out = "\"";
  for (char c : s) {
    if (c == '"' || c == '\\') out += '\\';
    out += c;
  }
  return out + "\"";
}

template <typename T>
std::string ToText(const T& v) {
  if constexpr (std::is_same_v<T, bool>) {
    return v ? "true" : "false";
  } else if constexpr (std::is_enum_v<T>) {
    return EnumText<T>::Name(v);
  } else if constexpr (std::is_floating_point_v<T>) {
    return FormatDouble(v);
  } else if constexpr (std::is_integral_v<T>) {
    return std::to_string(v);
  } else if constexpr (std::is_same_v<T, std::string>) {
    return Quote(v);
  } else if constexpr (std::is_same_v<T, std::filesystem::path>) {
    return Quote(v.string());
  } else {
    std::string out = "[";
    for (size_t i = 0; i < v.size(); ++i) out += (i ? ", " : "") + ToText(v[i]);
    return out + "]";
  }
}

template <typename T>
void FromNode(const YAML::Node& node, T* v) {
  if constexpr (std::is_enum_v<T>) {
    *v = EnumText<T>::Parse(node.as<std::string>());
  } else if constexpr (std::is_same_v<T, std::filesystem::path>) {
    *v = node.as<std::string>();
  } else if constexpr (IsArray<T>::value) {
    if (!node.IsSequence() || node.size() != v->size())
      throw Error(Concat("expected a list of ", v->size(), " values"));
    for (size_t i = 0; i < v->size(); ++i) FromNode(node[i], &(*v)[i]);
  } else if constexpr (IsVector<T>::value) {
    if (!node.IsSequence()) throw Error("expected a list");
    v->resize(node.size());
    for (size_t i = 0; i < v->size(); ++i) FromNode(node[i], &(*v)[i]);
  } else {
    *v = node.as<T>();
  }
}

template <typename T>
std::string RangeText(const OptionField<T>& f) {
  return Concat(f.lo_open ? "(" : "[", FormatDouble(f.lo), ", ", FormatDouble(f.hi), "]");
}

}  // namespace option_detail

// Validates every field: required ones are not empty, its range (numbers
// must be finite) and its check. Messages name the stage and the flag (or key).
template <typename Options>
void ValidateFields(const Options& options, const std::string& stage) {
  const_cast<Options&>(options).VisitFields([&](const auto& f) {
    using T = std::decay_t<decltype(*f.value)>;
    const std::string name = FieldFlag(f).empty() ? f.key : FieldFlag(f);
    if constexpr (option_detail::HasEmpty<T>::value) {
      BIPM_CHECK(!f.required || !f.value->empty(), stage, ": ", name, " is required");
    }
    if constexpr (std::is_arithmetic_v<T> && !std::is_same_v<T, bool>) {
      if (f.has_range) {
        const double v = static_cast<double>(*f.value);
        const bool ok = std::isfinite(v) && (f.lo_open ? v > f.lo : v >= f.lo) && v <= f.hi;
        BIPM_CHECK(ok, stage, ": ", name, " must be in ", option_detail::RangeText(f), ", got ",
                   option_detail::ToText(*f.value));
      }
    }
    if (f.check) {
      try {
        f.check(*f.value);
      } catch (const Error& e) {
        throw Error(Concat(stage, ": ", name, ": ", e.what()));
      }
    }
  });
}

// "  key: value\n" for every field whose role is kOutput or kRecord.
template <typename Options>
std::string FieldsToYaml(const Options& options, const std::string& indent = "  ") {
  std::string out;
  const_cast<Options&>(options).VisitFields([&](const auto& f) {
    if (f.role == FieldRole::kRun) return;
    out += indent + f.key + ": " + option_detail::ToText(*f.value) + "\n";
  });
  return out;
}

// Canonical "key=value;" text of every kOutput field (the item hash's input).
template <typename Options>
std::string FieldsDescribe(const Options& options) {
  std::string out;
  const_cast<Options&>(options).VisitFields([&](const auto& f) {
    if (f.role != FieldRole::kOutput) return;
    out += std::string(f.key) + "=" + option_detail::ToText(*f.value) + ";";
  });
  return out;
}

// The same fields as a one-line JSON object: {"key": value, ...} (enums as
// strings; strings and paths escaped as FieldsToYaml does).
template <typename Options>
std::string FieldsToJson(const Options& options) {
  std::string out;
  const_cast<Options&>(options).VisitFields([&](const auto& f) {
    using T = std::decay_t<decltype(*f.value)>;
    if (f.role == FieldRole::kRun) return;
    std::string value = option_detail::ToText(*f.value);
    if constexpr (std::is_enum_v<T>) value = option_detail::Quote(value);
    out += (out.empty() ? "{\"" : ", \"") + std::string(f.key) + "\": " + value;
  });
  return out.empty() ? "{}" : out + "}";
}

// `text` as one shell word: single-quoted where a shell would expand or
// split it (or when empty).
inline std::string ShellWord(const std::string& text) {
  if (!text.empty() && text.find_first_of(" *?[]$'\"\\`;&|<>()~") == std::string::npos) {
    return text;
  }
  std::string quoted = "'";
  for (char c : text) quoted += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return quoted + "'";
}

namespace option_detail {

// A value as the command line takes it: text and paths as they are.
template <typename T>
std::string WordText(const T& v) {
  if constexpr (std::is_same_v<T, std::string>) {
    return v;
  } else if constexpr (std::is_same_v<T, std::filesystem::path>) {
    return v.string();
  } else {
    return ToText(v);
  }
}

// The words of one field on a command line; none where the value is empty
// text or an empty list, or a bool that leaves its flag unset.
template <typename T>
std::string CommandWords(const OptionField<T>& f, const std::string& flag) {
  const T& v = *f.value;
  const std::string prefix = flag[0] == '-' ? " " + flag + " " : " ";
  if constexpr (std::is_same_v<T, bool>) {
    const bool negated = flag.rfind("--no-", 0) == 0;
    return v != negated ? " " + flag : "";
  } else if constexpr (IsVector<T>::value || IsArray<T>::value) {
    if (v.empty()) return "";
    std::string out, joined;
    for (const auto& item : v) {
      const std::string text = WordText(item);
      out += (IsArray<T>::value && !out.empty() ? " " : prefix) + ShellWord(text);
      joined += (joined.empty() ? "" : std::string(1, f.delimiter)) + text;
    }
    return f.delimiter ? prefix + ShellWord(joined) : out;
  } else {
    const std::string text = WordText(v);
    return text.empty() ? "" : prefix + ShellWord(text);
  }
}

}  // namespace option_detail

// The canonical command line of the recorded fields (role kOutput or
// kRecord, with a flag), in field order: `command`, then a positional's
// value, a set bool's flag, a list joined by its delimiter (else its flag per
// value) or the flag and the value; empty values are left out.
template <typename Options>
std::string FieldsCommandLine(const Options& options, const std::string& command) {
  std::string out = command;
  const_cast<Options&>(options).VisitFields([&](const auto& f) {
    const std::string flag = FieldFlag(f);
    if (f.role == FieldRole::kRun || flag.empty()) return;
    out += option_detail::CommandWords(f, flag);
  });
  return out;
}

// Reads the keys FieldsToYaml writes from a YAML map; absent keys keep their
// values. Throws Error naming the key on a bad value.
template <typename Options>
void FieldsFromYaml(const YAML::Node& map, Options* options) {
  options->VisitFields([&](const auto& f) {
    if (f.role == FieldRole::kRun) return;
    const YAML::Node node = map[f.key];
    if (!node) return;
    try {
      option_detail::FromNode(node, f.value);
    } catch (const std::exception& e) {
      throw Error(Concat("option ", f.key, ": ", e.what()));
    }
  });
}

}  // namespace bipm
