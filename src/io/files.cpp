#include "uslc/io/files.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <iostream>
#include <stdexcept>

namespace uslc {
namespace {

namespace fs = std::filesystem;

std::string quoted(const fs::path& p) {
  std::string text(1, '\'');
  text += p.native();
  text += '\'';
  return text;
}

[[noreturn]] void fail(const std::string& what, const fs::path& path, const std::string& cause) {
  throw std::runtime_error(what + " " + quoted(path) + ": " + cause);
}

//! The process's umask, read once (umask() can only be read by setting it).
mode_t current_umask() {
  static const mode_t mask = [] {
    const mode_t m = ::umask(022);
    ::umask(m);
    return m;
  }();
  return mask;
}

//! Writes all of content to fd; returns 0 or the errno of the failure (close included).
int write_all_and_close(int fd, std::string_view content) {
  std::size_t done = 0;
  int err = 0;
  while (done < content.size()) {
    const ssize_t n = ::write(fd, content.data() + done, content.size() - done);
    if (n > 0)
      done += static_cast<std::size_t>(n);
    else if (n < 0 && errno == EINTR)
      continue;
    else {
      err = n < 0 ? errno : EIO;
      break;
    }
  }
  if (::close(fd) != 0 && err == 0 && errno != EINTR) err = errno;
  return err;
}

//! A FIFO, a device, a symlink: opened and written, never replaced.
void write_through(const fs::path& path, std::string_view content) {
  int fd = ::open(path.c_str(), O_WRONLY | O_CLOEXEC | O_NOCTTY);
  if (fd < 0) fail("cannot write", path, std::strerror(errno));
  struct stat st {
  }, out{};
  // /dev/stdout redirected to a file: write through uslc's own stdout (its offset), so the
  // samples and the printed results follow each other instead of overwriting each other.
  if (::fstat(fd, &st) == 0 && ::fstat(STDOUT_FILENO, &out) == 0 && st.st_dev == out.st_dev &&
      st.st_ino == out.st_ino && S_ISREG(st.st_mode)) {
    ::close(fd);
    std::cout.flush();
    std::fflush(stdout);
    fd = ::dup(STDOUT_FILENO);
    if (fd < 0) fail("cannot write", path, std::strerror(errno));
    if (const int err = write_all_and_close(fd, content))
      fail("cannot write", path, std::strerror(err));
    return;
  }
  if (::fstat(fd, &st) == 0 && S_ISREG(st.st_mode) && ::ftruncate(fd, 0) != 0) {
    const int err = errno;
    ::close(fd);
    fail("cannot write", path, std::strerror(err));
  }
  if (const int err = write_all_and_close(fd, content))
    fail("cannot write", path, std::strerror(err));
}

//! "DIR/.NAME<kind>XXXXXX": a hidden sibling's template for mkstemp/mkdtemp.
std::string temporary_template(const fs::path& dir, const fs::path& name, const char* kind) {
  std::string file(1, '.');
  file += name.native();
  file += kind;
  file += "XXXXXX";
  return (dir / file).string();
}

fs::path parent_of(const fs::path& path) {
  return path.has_parent_path() ? path.parent_path() : fs::path(".");
}

//! "out/" names the folder out: drop the empty last element.
fs::path without_trailing_slash(const fs::path& p) {
  return !p.has_filename() && p.has_parent_path() ? p.parent_path() : p;
}

fs::path resolved(const fs::path& p) {
  std::error_code ec;
  fs::path r = fs::weakly_canonical(fs::absolute(p, ec), ec);
  return ec ? fs::absolute(p).lexically_normal() : r;
}

}  // namespace

void write_file_atomically(const fs::path& path, std::string_view content) {
  struct stat st {};
  mode_t mode = 0666 & ~current_umask();
  if (::lstat(path.c_str(), &st) == 0) {
    if (S_ISDIR(st.st_mode)) fail("cannot write", path, "it is a folder");
    if (!S_ISREG(st.st_mode)) return write_through(path, content);
    mode = st.st_mode & 07777;  // a replaced file keeps its permissions
  } else if (errno != ENOENT) {
    fail("cannot write", path, std::strerror(errno));
  }
  const fs::path dir = parent_of(path);
  std::string temp = temporary_template(dir, path.filename(), ".tmp.");
  const int fd = ::mkostemp(temp.data(), O_CLOEXEC);
  if (fd < 0)
    fail("cannot write", path,
         std::string("cannot create a file in ") + quoted(dir) + ": " + std::strerror(errno));
  ::fchmod(fd, mode);
  int err = write_all_and_close(fd, content);
  if (err == 0 && std::rename(temp.c_str(), path.c_str()) != 0) err = errno;
  if (err != 0) {
    ::unlink(temp.c_str());
    fail("cannot write", path, std::strerror(err));
  }
}

void check_output_file(const fs::path& path, std::string_view what) {
  const std::string name = std::string(what) + " " + quoted(path);
  if (path.empty()) throw std::runtime_error(std::string(what) + ": an empty path");
  struct stat st {};
  if (::lstat(path.c_str(), &st) == 0) {
    if (S_ISDIR(st.st_mode)) throw std::runtime_error(name + " is a folder, not a file");
    if (!S_ISREG(st.st_mode)) return;  // written through
  }
  const fs::path dir = parent_of(path);
  if (::stat(dir.c_str(), &st) != 0 || !S_ISDIR(st.st_mode))
    throw std::runtime_error(name + ": the folder " + quoted(dir) + " does not exist");
  if (::access(dir.c_str(), W_OK) != 0)
    throw std::runtime_error(name + ": the folder " + quoted(dir) +
                             " is not writable: " + std::strerror(errno));
}

bool same_file(const fs::path& a, const fs::path& b) {
  std::error_code ec;
  if (fs::exists(a, ec) && fs::exists(b, ec)) return fs::equivalent(a, b, ec);
  return resolved(a) == resolved(b);
}

bool inside_folder(const fs::path& path, const fs::path& folder) {
  const fs::path p = resolved(path), f = resolved(without_trailing_slash(folder));
  auto pi = p.begin();
  for (auto fi = f.begin(); fi != f.end(); ++fi, ++pi) {
    if (fi->empty()) continue;  // a trailing separator
    if (pi == p.end() || *pi != *fi) return false;
  }
  return true;
}

void refuse_overlapping_files(const std::vector<NamedPath>& outputs,
                              const std::vector<NamedPath>& inputs) {
  for (std::size_t i = 0; i < outputs.size(); ++i) {
    const NamedPath& o = outputs[i];
    if (o.path.empty()) continue;
    for (std::size_t j = i + 1; j < outputs.size(); ++j)
      if (!outputs[j].path.empty() && same_file(o.path, outputs[j].path))
        throw std::runtime_error(o.option + " " + quoted(o.path) + " and " + outputs[j].option +
                                 " " + quoted(outputs[j].path) + " are the same file");
    for (const NamedPath& in : inputs)
      if (!in.path.empty() && same_file(o.path, in.path))
        throw std::runtime_error(o.option + " " + quoted(o.path) + " would overwrite the input " +
                                 in.option + " " + quoted(in.path));
  }
}

// ---------------------------------------------------------------------------------------------

StagedFolder::StagedFolder(const fs::path& target, std::string_view what) {
  const std::string name = std::string(what) + " " + quoted(target);
  if (target.empty()) throw std::runtime_error(std::string(what) + ": an empty path");
  target_ = fs::absolute(without_trailing_slash(target)).lexically_normal();
  target_ = without_trailing_slash(target_);
  std::error_code ec;
  const fs::file_status link = fs::symlink_status(target_, ec);
  if (fs::is_symlink(link)) {
    if (!fs::is_directory(target_, ec))
      throw std::runtime_error(name + " is a symlink that does not point to a folder");
    target_ = fs::canonical(target_);
  } else if (fs::exists(link) && !fs::is_directory(link)) {
    throw std::runtime_error(name + " exists and is not a folder");
  }
  const fs::path parent = target_.parent_path();
  fs::create_directories(parent, ec);
  if (ec)
    throw std::runtime_error(name + ": cannot create " + quoted(parent) + ": " + ec.message());
  std::string temp = temporary_template(parent, target_.filename(), ".tmp.");
  if (::mkdtemp(temp.data()) == nullptr)
    throw std::runtime_error(name + ": cannot create a folder in " + quoted(parent) + ": " +
                             std::strerror(errno));
  staging_ = temp;
}

StagedFolder::StagedFolder(StagedFolder&& other) noexcept
    : target_(std::move(other.target_)), staging_(std::move(other.staging_)), done_(other.done_) {
  other.done_ = true;
}

StagedFolder::~StagedFolder() {
  if (done_ || staging_.empty()) return;
  std::error_code ignored;
  fs::remove_all(staging_, ignored);
}

void StagedFolder::commit() {
  if (done_) throw std::logic_error("StagedFolder::commit: already committed");
  done_ = true;
  std::error_code ignored;
  const auto fail_commit = [&](const std::string& cause) {
    fs::remove_all(staging_, ignored);
    throw std::runtime_error("cannot write the folder " + quoted(target_) + ": " + cause);
  };
  ::chmod(staging_.c_str(), 0777 & ~current_umask());  // mkdtemp made it 0700
  struct stat st {};
  if (::lstat(target_.c_str(), &st) != 0) {
    if (std::rename(staging_.c_str(), target_.c_str()) != 0) fail_commit(std::strerror(errno));
    return;
  }
  if (!S_ISDIR(st.st_mode)) fail_commit("it is no longer a folder");
  // Swap the two folders in one step; the old report then sits in the temporary name.
  if (::renameat2(AT_FDCWD, staging_.c_str(), AT_FDCWD, target_.c_str(), RENAME_EXCHANGE) == 0) {
    fs::remove_all(staging_, ignored);
    return;
  }
  // A file system without the exchange: move the old folder aside, the new one in.
  std::string aside = temporary_template(target_.parent_path(), target_.filename(), ".old.");
  if (::mkdtemp(aside.data()) == nullptr) fail_commit(std::strerror(errno));
  if (std::rename(target_.c_str(), aside.c_str()) != 0) {
    const int err = errno;
    ::rmdir(aside.c_str());
    fail_commit(std::strerror(err));
  }
  if (std::rename(staging_.c_str(), target_.c_str()) != 0) {
    const int err = errno;
    std::rename(aside.c_str(), target_.c_str());  // put the old one back
    fail_commit(std::strerror(err));
  }
  fs::remove_all(aside, ignored);
}

void StagedFolder::commit_only(const std::vector<std::string>& names) {
  if (done_) throw std::logic_error("StagedFolder::commit_only: already committed");
  std::error_code ec;
  bool kept = false;
  for (const auto& entry : fs::directory_iterator(staging_, ec)) {
    const std::string file = entry.path().filename().string();
    if (std::find(names.begin(), names.end(), file) != names.end())
      kept = true;
    else
      fs::remove_all(entry.path(), ec);
  }
  if (kept) return commit();
  done_ = true;
  fs::remove_all(staging_, ec);
}

}  // namespace uslc
