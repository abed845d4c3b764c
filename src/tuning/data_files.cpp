#include "uslc/tuning/data_files.hpp"

#include <dlfcn.h>

#include <stdexcept>
#include <string>
#include <system_error>

// Set by CMakeLists.txt for this file alone.
#ifndef USLC_SOURCE_DIR
#define USLC_SOURCE_DIR ""
#endif
#ifndef USLC_INSTALL_DATA_DIR
#define USLC_INSTALL_DATA_DIR ""
#endif
#ifndef USLC_DATA_FROM_BINDIR
#define USLC_DATA_FROM_BINDIR "../share/uslc"
#endif
#ifndef USLC_DATA_FROM_PYTHONDIR
#define USLC_DATA_FROM_PYTHONDIR "../../../../share/uslc"
#endif

namespace uslc {
namespace fs = std::filesystem;
namespace {

//! The folder of the executable or shared object this function was linked into ("" if unknown).
//! A shared object (the Python module) is named by the loader with its path; the executable is
//! named as it was started (argv[0]: "uslc" when found in PATH), so it is read from /proc.
fs::path folder_of_this_code() {
  Dl_info info{};
  std::error_code ec;
  fs::path file;
  if (dladdr(reinterpret_cast<void*>(&folder_of_this_code), &info) != 0 && info.dli_fname != nullptr)
    file = info.dli_fname;
  if (!file.is_absolute() || !fs::exists(file, ec)) file = fs::read_symlink("/proc/self/exe", ec);
  if (ec || file.empty()) return {};
  file = fs::canonical(file, ec);
  return ec ? fs::path{} : file.parent_path();
}

bool is_folder(const fs::path& p) {
  std::error_code ec;
  return !p.empty() && fs::is_directory(p, ec);
}

}  // namespace

std::vector<fs::path> data_directories() {
  std::vector<fs::path> candidates;
  if (const fs::path here = folder_of_this_code(); !here.empty()) {
    candidates.push_back((here / USLC_DATA_FROM_BINDIR).lexically_normal());
    candidates.push_back((here / USLC_DATA_FROM_PYTHONDIR).lexically_normal());
  }
  candidates.push_back(fs::path(USLC_SOURCE_DIR));
  candidates.push_back(fs::path(USLC_INSTALL_DATA_DIR));
  std::vector<fs::path> out;
  for (const fs::path& c : candidates) {
    bool seen = false;
    for (const fs::path& o : out) seen = seen || o == c;
    if (!seen && is_folder(c)) out.push_back(c);
  }
  return out;
}

fs::path find_data_file(const fs::path& path) {
  std::error_code ec;
  if (path.empty()) throw std::invalid_argument("file not found: an empty path");
  if (fs::exists(path, ec)) return path;
  std::string looked = ".";
  if (!path.is_absolute()) {
    for (const fs::path& dir : data_directories()) {
      const fs::path candidate = dir / path;
      if (fs::exists(candidate, ec)) return candidate;
      looked += ", " + dir.string();
    }
  }
  throw std::invalid_argument("file not found: " + path.string() + " (looked in " + looked + ")");
}

fs::path shipped_policy_path() { return find_data_file("models/uslc-policy.json"); }

}  // namespace uslc
