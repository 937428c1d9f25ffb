// OptionReader: reads a stage's options from a scene file (TOML) table and rejects unknown keys.
//
// Each stage's options are read by code that asks for every key it knows (Get / Table); whatever the
// file holds that nobody asked for is an error, reported with the nearest known key
// ("scene.toml: unknown key 'segmentation.profiles.cont' (did you mean 'count'?)"). A scene file is
// thus exactly the serialized options structs, and `run SCENE` and the single-stage commands share
// the same code. toml++ stays inside option_reader.cc.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace tomosinter::pipeline {

class OptionReader {
 public:
  // Parses `path`; throws FileError with the line and column of a syntax error.
  static OptionReader FromFile(const std::string& path);
  // Parses TOML text; `source` names it in messages.
  static OptionReader FromString(const std::string& text, const std::string& source);
  ~OptionReader();
  OptionReader(OptionReader&&) noexcept;
  OptionReader& operator=(OptionReader&&) noexcept;

  // True if the table has `key` (marks nothing as used).
  bool Has(const std::string& key) const;
  // Reads `key` into `*value` if present (left unchanged otherwise) and marks it known. Throws
  // OptionError naming file, dotted key, found type and expected type on a type mismatch.
  void Get(const std::string& key, double* value);
  void Get(const std::string& key, std::int64_t* value);
  void Get(const std::string& key, int* value);
  void Get(const std::string& key, bool* value);
  void Get(const std::string& key, std::string* value);
  void Get(const std::string& key, std::vector<double>* value);
  void Get(const std::string& key, std::vector<std::string>* value);
  // Reads a 3-vector [x, y, z] (numbers) or a 3-vector of integers (voxel indices); OptionError
  // naming the key when the array has another length or (integers) a fractional entry.
  void GetVec3(const std::string& key, double* xyz);
  void GetInt3(const std::string& key, std::int64_t* xyz);
  // Reads a non-negative integer (seeds).
  void GetUnsigned(const std::string& key, std::uint64_t* value);
  // Reads a scalar (number, integer, boolean or string) as text, for options set by name
  // (`Options::Set(key, text)`); returns false if absent. Marks the key known.
  bool GetText(const std::string& key, std::string* text);
  // Marks a key as known without reading it (for keys read elsewhere).
  void Declare(const std::string& key);
  // The sub-table `key` (empty reader if absent). Marks it known; its own keys are checked when
  // RejectUnknown() runs on this reader (recursively).
  OptionReader& Table(const std::string& key);
  // Names of sub-tables present (for tables of named entries, e.g. [materials.copper]).
  std::vector<std::string> TableNames() const;
  // Throws OptionError for the first key present in the file but never asked for.
  void RejectUnknown() const;
  // Dotted path of this table in the file, e.g. "segmentation.profiles".
  const std::string& path() const;
  const std::string& source() const;
  // The whole parsed document back as TOML text (for saving the options used beside the output).
  std::string ToToml() const;

 // Implementation (toml++ types); public only so option_reader.cc's helpers can name it.
  struct Impl;

 private:
  explicit OptionReader(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace tomosinter::pipeline
