#pragma once
//! Output files and folders, written safely: whole or not at all, through temporaries with
//! unique names (mkstemp, mkdtemp: created with O_EXCL, so a planted symlink is never followed),
//! and never replacing by a rename what is not a regular file (a FIFO, a device, /dev/stdout, a
//! symlink is written through instead).

#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

namespace uslc {

//! Writes content to path. A missing path or a regular file is replaced whole: the content goes
//! to a unique temporary file in the same folder (mkstemp), is flushed to disk and renamed over
//! the path. A path that exists and is not a regular file (FIFO, character device, symlink,
//! /dev/stdout) is opened and written through, never replaced. Throws std::runtime_error naming
//! the path and the cause (a folder, a missing parent folder, a full disk as with /dev/full);
//! a replaced file is then untouched and no temporary is left.
void write_file_atomically(const std::filesystem::path& path, std::string_view content);

//! Checks, before any work, that write_file_atomically(path, ...) can succeed as far as can be
//! known: not a folder, the parent folder exists and is writable. Throws std::runtime_error
//! naming `what` (e.g. "--csv") and the path.
void check_output_file(const std::filesystem::path& path, std::string_view what);

//! True if a and b name the same file: the same inode when both exist (hard links, symlinks,
//! "./x" and "x"), else the same path once made absolute and normalised (symlinks of the
//! existing part resolved).
bool same_file(const std::filesystem::path& a, const std::filesystem::path& b);

//! True if path lies inside folder (or is folder itself), both resolved as same_file does.
bool inside_folder(const std::filesystem::path& path, const std::filesystem::path& folder);

//! A named path of a command line, for the overlap checks below.
struct NamedPath {
  std::string option;  //!< e.g. "--expert-log"
  std::filesystem::path path;
};

//! Refuses (std::runtime_error naming both options) an output that is one of the inputs or one
//! of the other outputs; empty paths are skipped. Call it before any work.
void refuse_overlapping_files(const std::vector<NamedPath>& outputs,
                              const std::vector<NamedPath>& inputs);

//! A folder built whole or not at all: the files go into a fresh temporary sibling of the target
//! (mkdtemp, ".NAME.tmp.XXXXXX" beside it), and commit() puts it in place, replacing an earlier
//! folder whole (no file of an earlier run stays). Destroyed without commit() (an error, an
//! interruption), the temporary folder is removed. A target that is a symlink to a folder is
//! resolved: the folder it points to is replaced, the link stays.
class StagedFolder {
 public:
  //! Checks the target (not an existing file that is not a folder; its parent creatable and
  //! writable), creates the parent folders and the temporary folder. Throws std::runtime_error
  //! naming `what` (e.g. "--out") and the path.
  StagedFolder(const std::filesystem::path& target, std::string_view what);
  ~StagedFolder();
  StagedFolder(StagedFolder&& other) noexcept;
  StagedFolder& operator=(StagedFolder&&) = delete;
  StagedFolder(const StagedFolder&) = delete;
  StagedFolder& operator=(const StagedFolder&) = delete;

  //! Where to write (the temporary folder), until commit().
  const std::filesystem::path& path() const { return staging_; }
  //! The folder it becomes.
  const std::filesystem::path& target() const { return target_; }
  //! Replaces the target with the folder (an atomic exchange where the file system allows it).
  //! Throws std::runtime_error naming the target; the temporary folder is removed then.
  void commit();
  //! Keeps only the named entries of the folder (the rest is removed), then commit(): what must
  //! survive a failure (a plant transcript). With none of them present, nothing is committed
  //! and the earlier target stays.
  void commit_only(const std::vector<std::string>& names);

 private:
  std::filesystem::path target_, staging_;
  bool done_ = false;
};

}  // namespace uslc
