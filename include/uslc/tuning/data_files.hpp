#pragma once
//! The project's data files (the shipped policy models/uslc-policy.json, the cases in cases/):
//! found in the installation the running code belongs to, or in the source tree it was built
//! from, so that neither the CLI nor a program using the library needs a path to them.

#include <filesystem>
#include <vector>

namespace uslc {

//! The folders searched for data files, in order, those that exist only:
//! 1. the installation's data folder <prefix>/share/uslc, found relative to the executable or
//!    shared object holding this code (PREFIX/bin/uslc, the Python module in
//!    PREFIX/lib/python3/dist-packages/uslc/);
//! 2. the source tree the library was built from (a build tree's binaries);
//! 3. the data folder of the prefix configured at build time (CMAKE_INSTALL_PREFIX).
std::vector<std::filesystem::path> data_directories();

//! A data file: `path` as given when it exists (absolute, or relative to the working
//! directory), else `path` under the first data directory holding it. Throws
//! std::invalid_argument "file not found: <path> (looked in ., <dir>, ...)".
std::filesystem::path find_data_file(const std::filesystem::path& path);

//! The policy a case names by default, "models/uslc-policy.json", as found by find_data_file.
std::filesystem::path shipped_policy_path();

}  // namespace uslc
