#include "pipeline/option_reader.h"

#include <cmath>
#include <fstream>
#include <limits>
#include <map>
#include <set>
#include <sstream>

#include <toml++/toml.h>

#include "core/error.h"
#include "core/material.h"

namespace tomosinter::pipeline {

struct OptionReader::Impl {
  std::shared_ptr<toml::table> root;  // keeps the document alive for sub-readers
  toml::table* table = nullptr;
  std::string source;
  std::string path;
  std::set<std::string> known;
  std::map<std::string, std::unique_ptr<OptionReader>> children;

  std::string Dotted(const std::string& key) const { return path.empty() ? key : path + "." + key; }

  [[noreturn]] void TypeError(const std::string& key, const toml::node& n, const char* expected) const {
    std::ostringstream os;
    os << source << ": " << Dotted(key) << " has type " << n.type() << "; expected " << expected;
    if (n.source().begin) os << " (line " << n.source().begin.line << ")";
    throw OptionError(os.str());
  }
};

OptionReader::OptionReader(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
OptionReader::~OptionReader() = default;
OptionReader::OptionReader(OptionReader&&) noexcept = default;
OptionReader& OptionReader::operator=(OptionReader&&) noexcept = default;

namespace {
OptionReader::Impl* NewImpl(std::shared_ptr<toml::table> root, toml::table* t, std::string source,
                            std::string path) {
  auto* i = new OptionReader::Impl;
  i->root = std::move(root);
  i->table = t;
  i->source = std::move(source);
  i->path = std::move(path);
  return i;
}
}  // namespace

OptionReader OptionReader::FromString(const std::string& text, const std::string& source) {
  try {
    auto root = std::make_shared<toml::table>(toml::parse(text, source));
    toml::table* t = root.get();
    return OptionReader(std::unique_ptr<Impl>(NewImpl(root, t, source, "")));
  } catch (const toml::parse_error& e) {
    std::ostringstream os;
    os << source << ":" << e.source().begin.line << ":" << e.source().begin.column
       << ": TOML syntax error: " << e.description();
    throw FileError(source, os.str().substr(source.size() + 2));
  }
}

OptionReader OptionReader::FromFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw FileError(path, "cannot open scene file");
  std::stringstream ss;
  ss << in.rdbuf();
  return FromString(ss.str(), path);
}

bool OptionReader::Has(const std::string& key) const {
  return impl_->table && impl_->table->contains(key);
}

void OptionReader::Declare(const std::string& key) { impl_->known.insert(key); }

void OptionReader::Get(const std::string& key, double* value) {
  impl_->known.insert(key);
  if (!Has(key)) return;
  const toml::node& n = *impl_->table->get(key);
  if (auto v = n.value_exact<double>()) *value = *v;
  else if (auto i = n.value_exact<std::int64_t>()) *value = static_cast<double>(*i);
  else impl_->TypeError(key, n, "a number");
}

void OptionReader::Get(const std::string& key, std::int64_t* value) {
  impl_->known.insert(key);
  if (!Has(key)) return;
  const toml::node& n = *impl_->table->get(key);
  if (auto i = n.value_exact<std::int64_t>()) *value = *i;
  else impl_->TypeError(key, n, "an integer");
}

void OptionReader::Get(const std::string& key, int* value) {
  std::int64_t v = *value;
  Get(key, &v);
  if (v < std::numeric_limits<int>::min() || v > std::numeric_limits<int>::max())
    throw OptionError(impl_->source + ": " + impl_->Dotted(key) + " = " + std::to_string(v) +
                      " is out of range for a 32-bit integer");
  *value = static_cast<int>(v);
}

void OptionReader::Get(const std::string& key, bool* value) {
  impl_->known.insert(key);
  if (!Has(key)) return;
  const toml::node& n = *impl_->table->get(key);
  if (auto b = n.value_exact<bool>()) *value = *b;
  else impl_->TypeError(key, n, "true or false");
}

void OptionReader::Get(const std::string& key, std::string* value) {
  impl_->known.insert(key);
  if (!Has(key)) return;
  const toml::node& n = *impl_->table->get(key);
  if (auto s = n.value_exact<std::string>()) *value = *s;
  else impl_->TypeError(key, n, "a string");
}

void OptionReader::Get(const std::string& key, std::vector<double>* value) {
  impl_->known.insert(key);
  if (!Has(key)) return;
  const toml::node& n = *impl_->table->get(key);
  const toml::array* a = n.as_array();
  if (!a) impl_->TypeError(key, n, "an array of numbers");
  std::vector<double> out;
  for (const auto& e : *a) {
    if (auto v = e.value_exact<double>()) out.push_back(*v);
    else if (auto i = e.value_exact<std::int64_t>()) out.push_back(static_cast<double>(*i));
    else impl_->TypeError(key, e, "an array of numbers");
  }
  *value = std::move(out);
}

void OptionReader::Get(const std::string& key, std::vector<std::string>* value) {
  impl_->known.insert(key);
  if (!Has(key)) return;
  const toml::node& n = *impl_->table->get(key);
  const toml::array* a = n.as_array();
  if (!a) impl_->TypeError(key, n, "an array of strings");
  std::vector<std::string> out;
  for (const auto& e : *a) {
    if (auto s = e.value_exact<std::string>()) out.push_back(*s);
    else impl_->TypeError(key, e, "an array of strings");
  }
  *value = std::move(out);
}

void OptionReader::GetVec3(const std::string& key, double* xyz) {
  impl_->known.insert(key);
  if (!Has(key)) return;
  std::vector<double> a;
  Get(key, &a);
  if (a.size() != 3)
    throw OptionError(impl_->source + ": " + impl_->Dotted(key) + " has " + std::to_string(a.size()) +
                      " entries; expected [x, y, z]");
  for (int k = 0; k < 3; ++k) xyz[k] = a[k];
}

void OptionReader::GetInt3(const std::string& key, std::int64_t* xyz) {
  double d[3] = {static_cast<double>(xyz[0]), static_cast<double>(xyz[1]), static_cast<double>(xyz[2])};
  GetVec3(key, d);
  for (int k = 0; k < 3; ++k) {
    if (d[k] != std::floor(d[k]) || std::abs(d[k]) > 9e15)
      throw OptionError(impl_->source + ": " + impl_->Dotted(key) + " entries must be integers (voxels)");
    xyz[k] = static_cast<std::int64_t>(d[k]);
  }
}

void OptionReader::GetUnsigned(const std::string& key, std::uint64_t* value) {
  std::int64_t v = static_cast<std::int64_t>(*value);
  Get(key, &v);
  if (v < 0)
    throw OptionError(impl_->source + ": " + impl_->Dotted(key) + " = " + std::to_string(v) + " must be >= 0");
  *value = static_cast<std::uint64_t>(v);
}

bool OptionReader::GetText(const std::string& key, std::string* text) {
  impl_->known.insert(key);
  if (!Has(key)) return false;
  const toml::node& n = *impl_->table->get(key);
  if (auto s = n.value_exact<std::string>()) *text = *s;
  else if (auto b = n.value_exact<bool>()) *text = *b ? "true" : "false";
  else if (auto i = n.value_exact<std::int64_t>()) *text = std::to_string(*i);
  else if (auto d = n.value_exact<double>()) {
    std::ostringstream os;
    os.precision(17);
    os << *d;
    *text = os.str();
  } else {
    impl_->TypeError(key, n, "a number, boolean or string");
  }
  return true;
}

OptionReader& OptionReader::Table(const std::string& key) {
  impl_->known.insert(key);
  auto it = impl_->children.find(key);
  if (it != impl_->children.end()) return *it->second;
  toml::table* sub = nullptr;
  if (Has(key)) {
    toml::node& n = *impl_->table->get(key);
    sub = n.as_table();
    if (!sub) impl_->TypeError(key, n, "a table");
  }
  auto child = std::unique_ptr<OptionReader>(new OptionReader(
      std::unique_ptr<Impl>(NewImpl(impl_->root, sub, impl_->source, impl_->Dotted(key)))));
  OptionReader& ref = *child;
  impl_->children.emplace(key, std::move(child));
  return ref;
}

std::vector<std::string> OptionReader::TableNames() const {
  std::vector<std::string> out;
  if (!impl_->table) return out;
  for (const auto& [k, v] : *impl_->table)
    if (v.is_table()) out.emplace_back(k.str());
  return out;
}

void OptionReader::RejectUnknown() const {
  if (!impl_->table) return;
  const std::vector<std::string> known(impl_->known.begin(), impl_->known.end());
  for (const auto& [k, v] : *impl_->table) {
    const std::string key(k.str());
    if (!impl_->known.count(key)) {
      std::ostringstream os;
      os << impl_->source << ": unknown key '" << impl_->Dotted(key) << "'";
      if (v.source().begin) os << " (line " << v.source().begin.line << ")";
      if (!known.empty()) os << "; did you mean '" << NearestKey(key, known) << "'?";
      throw OptionError(os.str());
    }
  }
  for (const auto& [k, child] : impl_->children) child->RejectUnknown();
}

const std::string& OptionReader::path() const { return impl_->path; }
const std::string& OptionReader::source() const { return impl_->source; }

std::string OptionReader::ToToml() const {
  std::ostringstream os;
  if (impl_->table) os << *impl_->table;
  return os.str();
}

}  // namespace tomosinter::pipeline
