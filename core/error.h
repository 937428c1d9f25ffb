// Error types shared by every layer. Libraries throw; only the CLI catches, prints one line and exits
// non-zero. Messages name the offending value and the violated constraint (after Ceres'
// "Solver::Options::x = v. Violated constraint: ...").
#pragma once

#include <sstream>
#include <stdexcept>
#include <string>
#include <string_view>

namespace tomosinter {

// Base of all tomosinter errors.
class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Bad user input: a file that is corrupt or of the wrong kind, a nonsense parameter, an unknown key.
class InputError : public Error {
 public:
  using Error::Error;
};

// An option or parameter violates a documented constraint.
class OptionError : public InputError {
 public:
  using InputError::InputError;
};

// A file cannot be read or written, or its content is not what it claims to be.
class FileError : public InputError {
 public:
  FileError(const std::string& path, const std::string& what)
      : InputError(path + ": " + what), path_(path) {}
  const std::string& path() const { return path_; }

 private:
  std::string path_;
};

// A numerical procedure failed (no convergence, singular system) in a way the caller may handle.
class NumericalError : public Error {
 public:
  using Error::Error;
};

// A capability that a later stage of development provides.
class NotImplementedError : public Error {
 public:
  using Error::Error;
};

namespace internal {
template <typename T>
std::string ToString(const T& v) {
  std::ostringstream os;
  os.precision(10);
  os << v;
  return os.str();
}
}  // namespace internal

// Throws OptionError("<name> = <value>. Violated constraint: <constraint>") unless `ok`.
template <typename T>
void CheckOption(bool ok, std::string_view name, const T& value, std::string_view constraint) {
  if (!ok) {
    throw OptionError(std::string(name) + " = " + internal::ToString(value) +
                      ". Violated constraint: " + std::string(constraint));
  }
}

}  // namespace tomosinter
