#include "dataset/manifest_select.h"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cctype>
#include <set>
#include <sstream>

#include "core/error.h"
#include "core/files.h"
#include "core/hash.h"

namespace bipm {
namespace {

// Tag files are a few bytes; anything this large is not a tags file.
constexpr uintmax_t kMaxTagsFileBytes = 1 << 20;
constexpr uintmax_t kMaxListFileBytes = 16 << 20;

bool IsNameChar(char c) {
  return !(std::isspace(static_cast<unsigned char>(c)) || c == ',' || c == '"' || c == '#' ||
           c == '/' || c == '\\' || c == ';' || static_cast<unsigned char>(c) < 0x20);
}

// A name that can stand unquoted in our CSV files and as a path component.
bool IsPlainName(const std::string& name) {
  if (name.empty() || name == "." || name == "..") return false;
  return std::all_of(name.begin(), name.end(), IsNameChar);
}

}  // namespace

std::vector<std::string> ReadTagsFile(const fs::path& yaml_file) {
  std::error_code ec;
  const uintmax_t size = fs::file_size(yaml_file, ec);
  if (ec) throw InputError(yaml_file.string(), "cannot read tags file: " + ec.message());
  if (size > kMaxTagsFileBytes) {
    throw InputError(yaml_file.string(), Concat("tags file too large (", size, " bytes)"));
  }
  const std::string text = ReadFileToString(yaml_file);
  YAML::Node root;
  try {
    root = YAML::Load(text);
  } catch (const YAML::Exception& e) {
    throw InputError(yaml_file.string(), e.mark.line + 1, "malformed YAML: " + e.msg);
  }
  std::vector<std::string> tags;
  if (root.IsNull()) return tags;  // an empty file: a traversal without tags
  if (!root.IsSequence()) {
    throw InputError(yaml_file.string(), root.Mark().line + 1,
                     "expected a YAML list of tags (\"- overcast\")");
  }
  std::set<std::string> seen;
  for (const auto& item : root) {
    const int64_t line = item.Mark().line + 1;
    if (!item.IsScalar()) throw InputError(yaml_file.string(), line, "tag is not a plain name");
    const std::string tag = Trim(item.Scalar());
    if (!IsPlainName(tag) || tag.find('*') != std::string::npos) {
      throw InputError(yaml_file.string(), line, Concat("bad tag name '", tag, "'"));
    }
    if (seen.insert(tag).second) tags.push_back(tag);
  }
  return tags;
}

namespace {
std::vector<fs::path> TagsFiles(const fs::path& dir) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) throw Error(Concat(dir.string(), ": tags directory not found"));
  std::vector<fs::path> files;
  for (const auto& entry : fs::directory_iterator(dir, ec)) {
    if (entry.path().extension() == ".yaml" && entry.is_regular_file())
      files.push_back(entry.path());
  }
  if (ec) throw Error(Concat(dir.string(), ": cannot list tags directory: ", ec.message()));
  std::sort(files.begin(), files.end());
  if (files.empty()) throw Error(Concat(dir.string(), ": no <traversal>.yaml tags files"));
  return files;
}
}  // namespace

std::vector<TraversalTags> ReadTagsDirectory(const fs::path& dir) {
  std::vector<TraversalTags> all;
  for (const auto& file : TagsFiles(dir)) {
    const std::string name = file.stem().string();
    if (!IsPlainName(name)) throw InputError(file.string(), "traversal name is not a plain name");
    all.push_back({name, ReadTagsFile(file)});
  }
  return all;
}

std::string HashTagsDirectory(const fs::path& dir) {
  std::string all;
  for (const auto& file : TagsFiles(dir)) {
    const std::string text = ReadFileToString(file);
    all += Concat(file.filename().string(), '\n', text.size(), '\n', text);
  }
  return HashHex(all);
}

bool TagMatches(const std::string& pattern, const std::string& tag) {
  if (!pattern.empty() && pattern.back() == '*') {
    return tag.compare(0, pattern.size() - 1, pattern, 0, pattern.size() - 1) == 0;
  }
  return pattern == tag;
}

void CheckTagPatterns(const std::vector<std::string>& patterns) {
  for (const auto& pattern : patterns) {
    BIPM_CHECK(!pattern.empty(), "empty tag");
    const std::string stem =
        pattern.back() == '*' ? pattern.substr(0, pattern.size() - 1) : pattern;
    BIPM_CHECK(!stem.empty() && IsPlainName(stem) && stem.find('*') == std::string::npos,
               "bad tag '", pattern, "' (no spaces or commas; '*' only at the end, for a prefix)");
  }
}

void CheckSelectionName(const std::string& name) {
  BIPM_CHECK(!name.empty() && std::all_of(name.begin(), name.end(),
                                          [](char c) {
                                            return std::isalnum(static_cast<unsigned char>(c)) ||
                                                   c == '_' || c == '.' || c == '-';
                                          }),
             "bad name '", name, "' (letters, digits, '_', '.', '-')");
}

void SelectOptions::Validate() const {
  ValidateFields(*this, "manifest select");
  for (const auto& pattern : include) {
    for (const auto& excluded : exclude) {
      BIPM_CHECK(!TagMatches(excluded, pattern) && !TagMatches(pattern, excluded),
                 "manifest select: tag '", pattern, "' is both included and excluded ('", excluded,
                 "')");
    }
  }
}

std::string SelectOptions::CommandLine() const {
  return FieldsCommandLine(*this, "bipm manifest select");
}

Selection SelectTraversals(const std::vector<TraversalTags>& all, const SelectOptions& options) {
  Selection selection;
  selection.considered = all.size();
  for (const auto& traversal : all) {
    std::vector<std::string> matched;
    bool ok = true;
    for (const auto& pattern : options.include) {
      const auto it =
          std::find_if(traversal.tags.begin(), traversal.tags.end(),
                       [&](const std::string& tag) { return TagMatches(pattern, tag); });
      if (it == traversal.tags.end()) {
        ok = false;
        break;
      }
      matched.push_back(*it);
    }
    for (const auto& pattern : options.exclude) {
      for (const auto& tag : traversal.tags) ok = ok && !TagMatches(pattern, tag);
    }
    if (!ok) continue;
    std::string reason = matched.empty() ? "tags: any" : "tags: " + JoinStrings(matched, ",");
    if (!options.exclude.empty()) reason += "; none of: " + JoinStrings(options.exclude, ",");
    selection.traversals.push_back({traversal.traversal, traversal.tags, reason});
  }
  std::sort(selection.traversals.begin(), selection.traversals.end(),
            [](const auto& a, const auto& b) { return a.traversal < b.traversal; });
  return selection;
}

std::string FormatSelectionCsv(const Selection& selection, const SelectOptions& options,
                               const std::string& tags_hash) {
  std::ostringstream out;
  out << "# bipm manifest selection '" << options.name << "'\n";
  out << "# command: " << options.CommandLine() << "\n";
  out << "# rule: all of {" << JoinStrings(options.include, ", ") << "}, none of {"
      << JoinStrings(options.exclude, ", ")
      << "}; exact tag names, a trailing '*' matches by prefix\n";
  out << "# source: " << selection.considered << " tags files, content hash " << tags_hash << "; "
      << selection.traversals.size() << " selected\n";
  out << (options.table ? "traversal,tags\n" : "traversal,reason\n");
  for (const auto& traversal : selection.traversals) {
    out << traversal.traversal << ","
        << CsvField(options.table ? JoinStrings(traversal.tags, ";") : traversal.reason) << "\n";
  }
  return out.str();
}

std::string RunManifestSelect(const SelectOptions& options, Selection* selection_out) {
  options.Validate();
  const Selection selection = SelectTraversals(ReadTagsDirectory(options.tags_dir), options);
  const std::string text =
      FormatSelectionCsv(selection, options, HashTagsDirectory(options.tags_dir));
  if (!options.out.empty()) {
    if (options.out.has_parent_path()) CreateDirectories(options.out.parent_path());
    WriteFileAtomic(options.out, text);
  }
  if (selection_out) *selection_out = selection;
  return text;
}

TraversalList ReadTraversalList(const fs::path& list_file) {
  std::error_code ec;
  const uintmax_t size = fs::file_size(list_file, ec);
  if (ec) throw InputError(list_file.string(), "cannot read traversal list: " + ec.message());
  if (size > kMaxListFileBytes) {
    throw InputError(list_file.string(), Concat("traversal list too large (", size, " bytes)"));
  }
  const std::string text = ReadFileToString(list_file);
  TraversalList list;
  list.list_file = list_file;
  list.content_hash = HashHex(text);
  std::set<std::string> seen;
  std::istringstream in(text);
  std::string raw;
  int64_t line_number = 0;
  while (std::getline(in, raw)) {
    ++line_number;
    const std::string line = Trim(raw);
    if (line.empty() || line[0] == '#') continue;
    const std::string name = Trim(line.substr(0, line.find(',')));
    if (name == "traversal") continue;  // the CSV header
    if (!IsPlainName(name)) {
      throw InputError(list_file.string(), line_number, Concat("bad traversal name '", name, "'"));
    }
    if (!seen.insert(name).second) {
      throw InputError(list_file.string(), line_number, Concat("duplicate traversal '", name, "'"));
    }
    list.names.push_back(name);
  }
  if (list.names.empty()) throw Error(Concat(list_file.string(), ": traversal list is empty"));
  return list;
}

std::vector<fs::path> ResolveTraversalList(const fs::path& list_file, const fs::path& root,
                                           std::string* content_hash) {
  const TraversalList list = ReadTraversalList(list_file);
  std::vector<fs::path> paths;
  for (const auto& name : list.names) paths.push_back(root / name);
  if (content_hash) *content_hash = list.content_hash;
  return paths;
}

}  // namespace bipm
