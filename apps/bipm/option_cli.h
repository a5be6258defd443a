// CLI11 binding of an options struct's field list (core/option_fields.h):
// every field with a flag becomes an option with its doc and default, so a
// new field reaches the command line without a line here.
#pragma once

#include <CLI/CLI.hpp>
#include <filesystem>
#include <string>
#include <type_traits>
#include <vector>

#include "core/option_fields.h"

namespace bipm::app {

// The CLI11 option of one field with a flag (a "--no-x" flag is a callback).
template <typename T>
CLI::Option* AddField(CLI::App* app, const OptionField<T>& f, const std::string& flag) {
  T* v = f.value;
  const std::string doc = f.doc;
  if constexpr (std::is_same_v<T, bool>) {
    if (flag.rfind("--no-", 0) == 0) {
      return app->add_flag_callback(
          flag, [v] { *v = false; }, "Turn off (default on): " + doc);
    }
    return app->add_flag(flag, *v, doc);
  } else if constexpr (std::is_enum_v<T>) {
    // A bad name is a parse error (usage and exit 2), not an Error thrown
    // out of CLI11's parse (which aborted the process).
    return app
        ->add_option_function<std::string>(
            flag,
            [v, flag](const std::string& s) {
              try {
                *v = EnumText<T>::Parse(s);
              } catch (const Error& e) {
                throw CLI::ValidationError(flag, e.what());
              }
            },
            doc)
        ->default_str(EnumText<T>::Name(*v));
  } else if constexpr (std::is_same_v<T, std::filesystem::path>) {
    return app->add_option_function<std::string>(
        flag, [v](const std::string& s) { *v = s; }, doc);
  } else if constexpr (std::is_same_v<T, std::vector<std::filesystem::path>>) {
    return app->add_option_function<std::vector<std::string>>(
        flag,
        [v](const std::vector<std::string>& list) {
          for (const auto& s : list) v->emplace_back(s);
        },
        doc);
  } else if constexpr (option_detail::IsVector<T>::value) {
    // Repeatable (--set a=1 --set b=2): the values in order; a default shown
    // only where there is one (--bench-threads 1 2).
    CLI::Option* option = app->add_option(flag, *v, doc);
    return v->empty() ? option : option->capture_default_str();
  } else if constexpr (option_detail::IsArray<T>::value) {
    using E = typename T::value_type;
    return app
        ->add_option_function<std::vector<E>>(
            flag,
            [v](const std::vector<E>& list) {
              for (size_t i = 0; i < v->size() && i < list.size(); ++i) (*v)[i] = list[i];
            },
            doc)
        ->expected(static_cast<int>(std::tuple_size<T>::value))
        ->default_str(option_detail::ToText(*v));
  } else {
    return app->add_option(flag, *v, doc)->capture_default_str();
  }
}

template <typename T>
void BindField(CLI::App* app, const OptionField<T>& f) {
  const std::string flag = FieldFlag(f);
  if (flag.empty()) return;
  CLI::Option* option = AddField(app, f, flag);
  if (f.required) option->required();
  if (f.delimiter) option->delimiter(f.delimiter);
}

// Binds every field of *options (which must outlive the parse).
template <typename Options>
void BindFields(CLI::App* app, Options* options) {
  options->VisitFields([app](const auto& f) { BindField(app, f); });
}

}  // namespace bipm::app
