// Choosing RobotCar traversals by their condition tags (`bipm manifest select`)
// and reading the resulting selection files back (`--list FILE --root DIR`).
//
// Tags directory layout (the SDK's tags/): one YAML file per traversal, named
// `<traversal>.yaml`, holding a YAML list of tag names (an empty file = no tags).
//
// Selection file (CSV, written by FormatSelectionCsv):
//   # comment lines (command, rule, source hash)
//   traversal,reason
//   2014-11-25-09-18-32,"tags: overcast; none of: rain,partial,alternate-route"
// Table file (`--table`): header `traversal,tags`, tags joined by ';'.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "core/option_fields.h"

namespace bipm {

namespace fs = std::filesystem;

// The condition tags of one traversal, in file order, duplicates removed.
struct TraversalTags {
  std::string traversal;
  std::vector<std::string> tags;
};

// Reads one tags file. Throws InputError naming the file (and line) for
// malformed YAML, a non-list document, non-scalar or bad tag names.
std::vector<std::string> ReadTagsFile(const fs::path& yaml_file);

// Reads every `*.yaml` in `dir`, sorted by traversal name. Throws Error when
// `dir` is missing or holds no tags file.
std::vector<TraversalTags> ReadTagsDirectory(const fs::path& dir);

// Content hash of a tags directory (names and bytes of every *.yaml, sorted),
// so a selection records exactly which tag facts it came from.
std::string HashTagsDirectory(const fs::path& dir);

// A tag pattern matches a tag when equal to it, or, when the pattern ends in
// '*', when the tag starts with the rest (`alternate-route*` matches
// `alternate-route` and `alternate-route134`). Matching is case-sensitive
// (RobotCar tags are lower case).
bool TagMatches(const std::string& pattern, const std::string& tag);

// Throws Error unless every pattern is a tag name, optionally ending in '*'
// (no spaces or commas; '*' only at the end, for a prefix).
void CheckTagPatterns(const std::vector<std::string>& patterns);
// Throws Error unless `name` is a selection name ([A-Za-z0-9_.-]+).
void CheckSelectionName(const std::string& name);

struct SelectOptions {
  // Directory of <traversal>.yaml tag files. Required.
  fs::path tags_dir;
  // Tag patterns that must ALL be present. Default: none (every traversal).
  std::vector<std::string> include;
  // Tag patterns of which NONE may be present. Default: none.
  std::vector<std::string> exclude;
  // Selection name recorded in the header ([A-Za-z0-9_.-]). Default "selection".
  std::string name = "selection";
  // Output CSV; empty (default) = returned only (the CLI prints it to stdout).
  fs::path out;
  // Write the `traversal,tags` table (every tag of each selected traversal)
  // instead of `traversal,reason`. Default false.
  bool table = false;

  // The one list of the fields (core/option_fields.h): the CLI, Validate and
  // the file's command line (every field but out, in this order).
  template <typename V>
  void VisitFields(V&& visit) {
    // Recorded, not an output: the file hashes the directory's contents.
    visit(Field("tags_dir", tags_dir, "Directory of <traversal>.yaml tag lists (the SDK's tags/)")
              .Required()
              .Role(FieldRole::kRecord));
    visit(Field("include", include,
                "Tags that must all be present (comma separated; 'name*' = prefix)")
              .Delimiter(',')
              .Check(CheckTagPatterns));
    visit(Field("exclude", exclude,
                "Tags of which none may be present (comma separated; 'name*' = prefix)")
              .Delimiter(',')
              .Check(CheckTagPatterns));
    visit(Field("table", table, "Write 'traversal,tags' (all tags) instead of 'traversal,reason'"));
    visit(Field("name", name, "Selection name recorded in the file").Check(CheckSelectionName));
    visit(Field("out", out, "Output CSV (default: stdout)").Role(FieldRole::kRun));
  }

  // Throws Error naming the option: the fields' checks (a missing tags_dir,
  // an empty or malformed pattern, a bad name), and a pattern both included
  // and excluded.
  void Validate() const;
  // The canonical command line that reproduces this selection.
  std::string CommandLine() const;
};

struct SelectedTraversal {
  std::string traversal;
  std::vector<std::string> tags;  // all its tags
  std::string reason;             // "tags: overcast; none of: rain,partial"
};

struct Selection {
  std::vector<SelectedTraversal> traversals;  // sorted by name
  size_t considered = 0;                      // traversals in the tags directory
};

// Pure selection: every traversal having all `include` and none of `exclude`.
Selection SelectTraversals(const std::vector<TraversalTags>& all, const SelectOptions& options);

// The selection file's bytes (see the file comment). `tags_hash` goes into the
// header; pass HashTagsDirectory(options.tags_dir).
std::string FormatSelectionCsv(const Selection& selection, const SelectOptions& options,
                               const std::string& tags_hash);

// Validates, reads the tags directory, selects, writes options.out atomically
// when set, and returns the file's text.
std::string RunManifestSelect(const SelectOptions& options, Selection* selection = nullptr);

// A traversal list read from a selection/table CSV or a plain text file with
// one traversal name per line. '#' lines, blank lines and a header line whose
// first field is `traversal` are skipped; the name is the first CSV field.
struct TraversalList {
  fs::path list_file;
  std::string content_hash;        // HashHex of the file's bytes
  std::vector<std::string> names;  // in file order
};

// Throws InputError (file, line) for a bad or duplicate name (names must be a
// single path component: no '/', not '.' or '..'), Error for an empty list.
TraversalList ReadTraversalList(const fs::path& list_file);

// root / name for every traversal in the list, in list order. Does not check
// that they exist (`bipm manifest check` reports that). If `content_hash` is
// given, it receives the list file's hash (for the dataset manifest).
std::vector<fs::path> ResolveTraversalList(const fs::path& list_file, const fs::path& root,
                                           std::string* content_hash = nullptr);

}  // namespace bipm
