// Output files and folders written safely (uslc/io/files.hpp): whole or nothing, unique
// temporaries, never replacing what is not a regular file.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <thread>

#include "uslc/io/files.hpp"

namespace fs = std::filesystem;
using uslc::StagedFolder;

namespace {

fs::path scratch(const std::string& name) {
  const fs::path dir =
      fs::temp_directory_path() / ("uslc-test-io-" + name + "-" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

std::string read(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

std::vector<std::string> names_in(const fs::path& dir) {
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(dir)) names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  return names;
}

}  // namespace

TEST(WriteFile, CreatesAndReplacesWholeWithoutTemporaries) {
  const fs::path dir = scratch("write");
  uslc::write_file_atomically(dir / "a.csv", "one\n");
  EXPECT_EQ(read(dir / "a.csv"), "one\n");
  ::chmod((dir / "a.csv").c_str(), 0640);
  uslc::write_file_atomically(dir / "a.csv", "two\n");
  EXPECT_EQ(read(dir / "a.csv"), "two\n");
  struct stat st {};
  ::stat((dir / "a.csv").c_str(), &st);
  EXPECT_EQ(st.st_mode & 0777, 0640u);  // a replaced file keeps its permissions
  EXPECT_EQ(names_in(dir), std::vector<std::string>{"a.csv"});
  fs::remove_all(dir);
}

TEST(WriteFile, APlantedSymlinkAtAnOldFixedTemporaryNameIsNotFollowed) {
  const fs::path dir = scratch("planted");
  uslc::write_file_atomically(dir / "victim", "precious\n");
  for (const char* fixed : {"out.csv.tmp", ".out.csv.tmp", "out.csv.tmp-new"})
    fs::create_symlink(dir / "victim", dir / fixed);
  uslc::write_file_atomically(dir / "out.csv", "data\n");
  EXPECT_EQ(read(dir / "victim"), "precious\n");
  EXPECT_EQ(read(dir / "out.csv"), "data\n");
  fs::remove_all(dir);
}

TEST(WriteFile, SymlinkIsWrittenThroughNotReplaced) {
  const fs::path dir = scratch("symlink");
  uslc::write_file_atomically(dir / "target.csv", "old\n");
  fs::create_symlink("target.csv", dir / "link.csv");
  uslc::write_file_atomically(dir / "link.csv", "new\n");
  EXPECT_TRUE(fs::is_symlink(dir / "link.csv"));
  EXPECT_EQ(read(dir / "target.csv"), "new\n");
  fs::remove_all(dir);
}

TEST(WriteFile, FifoIsWrittenThroughNotReplaced) {
  const fs::path dir = scratch("fifo");
  const fs::path fifo = dir / "pipe";
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  std::string got;
  std::thread reader([&] { got = read(fifo); });
  uslc::write_file_atomically(fifo, "through the pipe\n");
  reader.join();
  EXPECT_EQ(got, "through the pipe\n");
  EXPECT_TRUE(fs::is_fifo(fifo));
  fs::remove_all(dir);
}

TEST(WriteFile, DevFullIsACleanErrorAndStaysADevice) {
  if (!fs::exists("/dev/full")) GTEST_SKIP() << "no /dev/full";
  try {
    uslc::write_file_atomically("/dev/full", "x");
    FAIL() << "no error";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("No space left on device"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("/dev/full"), std::string::npos) << e.what();
  }
  EXPECT_TRUE(fs::is_character_file("/dev/full"));
}

TEST(WriteFile, RefusesAFolderAndAMissingParent) {
  const fs::path dir = scratch("refuse");
  EXPECT_THROW(uslc::write_file_atomically(dir, "x"), std::runtime_error);
  EXPECT_THROW(uslc::write_file_atomically(dir / "no" / "such.csv", "x"), std::runtime_error);
  EXPECT_THROW(uslc::check_output_file(dir, "--csv"), std::runtime_error);
  EXPECT_THROW(uslc::check_output_file(dir / "no" / "such.csv", "--csv"), std::runtime_error);
  EXPECT_NO_THROW(uslc::check_output_file(dir / "new.csv", "--csv"));
  EXPECT_NO_THROW(uslc::check_output_file("/dev/null", "--csv"));
  EXPECT_TRUE(names_in(dir).empty());
  fs::remove_all(dir);
}

TEST(SameFile, SeesThroughOtherSpellingsAndLinks) {
  const fs::path dir = scratch("same");
  uslc::write_file_atomically(dir / "data.csv", "x\n");
  fs::create_symlink(dir / "data.csv", dir / "alias.csv");
  fs::create_hard_link(dir / "data.csv", dir / "hard.csv");
  EXPECT_TRUE(uslc::same_file(dir / "data.csv", dir / "." / "data.csv"));
  EXPECT_TRUE(uslc::same_file(dir / "data.csv", dir / "alias.csv"));
  EXPECT_TRUE(uslc::same_file(dir / "data.csv", dir / "hard.csv"));
  EXPECT_TRUE(uslc::same_file(dir / "new.csv", dir / "sub" / ".." / "new.csv"));  // neither exists
  EXPECT_FALSE(uslc::same_file(dir / "data.csv", dir / "new.csv"));
  EXPECT_TRUE(uslc::inside_folder(dir / "a" / "b.csv", dir));
  EXPECT_TRUE(uslc::inside_folder(dir / "a" / "b.csv", dir / "a" / ""));
  EXPECT_FALSE(uslc::inside_folder(dir / "ab.csv", dir / "a"));
  try {
    uslc::refuse_overlapping_files({{"--out", dir / "alias.csv"}}, {{"--data", dir / "data.csv"}});
    FAIL() << "no error";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("would overwrite the input --data"), std::string::npos)
        << e.what();
  }
  EXPECT_THROW(uslc::refuse_overlapping_files(
                   {{"--out", dir / "x.csv"}, {"--expert-log", dir / "./x.csv"}}, {}),
               std::runtime_error);
  EXPECT_NO_THROW(uslc::refuse_overlapping_files({{"--out", dir / "x.csv"}, {"--expert-log", ""}},
                                                 {{"--data", dir / "data.csv"}}));
  fs::remove_all(dir);
}

TEST(StagedFolder, ReplacesAnEarlierFolderWhole) {
  const fs::path dir = scratch("staged");
  fs::create_directories(dir / "report" / "responses");
  uslc::write_file_atomically(dir / "report" / "stale.csv", "old run\n");
  uslc::write_file_atomically(dir / "report" / "responses" / "experiment-99.csv", "old\n");
  {
    StagedFolder f(dir / "report", "--out");
    EXPECT_EQ(f.path().parent_path(), dir);
    EXPECT_NE(f.path().filename().string().find(".tmp."), std::string::npos);
    uslc::write_file_atomically(f.path() / "new.csv", "new run\n");
    EXPECT_EQ(read(dir / "report" / "stale.csv"), "old run\n");  // untouched until commit
    f.commit();
  }
  EXPECT_EQ(names_in(dir), std::vector<std::string>{"report"});
  EXPECT_EQ(names_in(dir / "report"), std::vector<std::string>{"new.csv"});
  struct stat st {};
  ::stat((dir / "report").c_str(), &st);
  EXPECT_NE(st.st_mode & 0055, 0u);  // readable by others as a normal folder (umask), not 0700
  fs::remove_all(dir);
}

TEST(StagedFolder, WithoutCommitNothingChanges) {
  const fs::path dir = scratch("abandon");
  fs::create_directories(dir / "report");
  uslc::write_file_atomically(dir / "report" / "kept.csv", "earlier\n");
  {
    StagedFolder f(dir / "report", "--out");
    uslc::write_file_atomically(f.path() / "half.csv", "half written\n");
  }  // an error or an interruption unwinds here
  EXPECT_EQ(names_in(dir), std::vector<std::string>{"report"});
  EXPECT_EQ(read(dir / "report" / "kept.csv"), "earlier\n");
  { StagedFolder f(dir / "fresh", "--out"); }
  EXPECT_FALSE(fs::exists(dir / "fresh"));
  fs::remove_all(dir);
}

TEST(StagedFolder, CommitOnlyKeepsTheNamedFilesAlone) {
  const fs::path dir = scratch("only");
  fs::create_directories(dir / "report");
  uslc::write_file_atomically(dir / "report" / "index.html", "earlier report\n");
  {
    StagedFolder f(dir / "report", "--out");
    uslc::write_file_atomically(f.path() / "plant-transcript.jsonl", "{}\n");
    uslc::write_file_atomically(f.path() / "cycles.csv", "partial\n");
    f.commit_only({"plant-transcript.jsonl"});
  }
  EXPECT_EQ(names_in(dir / "report"), std::vector<std::string>{"plant-transcript.jsonl"});
  {
    StagedFolder f(dir / "other", "--out");
    uslc::write_file_atomically(f.path() / "cycles.csv", "partial\n");
    f.commit_only({"plant-transcript.jsonl"});  // nothing to keep: nothing committed
  }
  EXPECT_FALSE(fs::exists(dir / "other"));
  fs::remove_all(dir);
}

TEST(StagedFolder, RefusesAFileAndFollowsASymlinkToAFolder) {
  const fs::path dir = scratch("kinds");
  uslc::write_file_atomically(dir / "file", "x\n");
  EXPECT_THROW(StagedFolder(dir / "file", "--out"), std::runtime_error);
  ASSERT_EQ(::mkfifo((dir / "fifo").c_str(), 0600), 0);
  EXPECT_THROW(StagedFolder(dir / "fifo", "--out"), std::runtime_error);
  EXPECT_THROW(StagedFolder("/dev/null", "--out"), std::runtime_error);
  fs::create_directories(dir / "real");
  fs::create_symlink(dir / "real", dir / "link");
  {
    StagedFolder f(dir / "link", "--out");
    uslc::write_file_atomically(f.path() / "r.csv", "r\n");
    f.commit();
  }
  EXPECT_TRUE(fs::is_symlink(dir / "link"));
  EXPECT_EQ(read(dir / "real" / "r.csv"), "r\n");
  EXPECT_EQ(read(dir / "file"), "x\n");
  fs::remove_all(dir);
}

TEST(StagedFolder, AParentThatCannotBeAFolderFailsBeforeAnyWork) {
  const fs::path dir = scratch("parent");
  uslc::write_file_atomically(dir / "file", "x\n");
  EXPECT_THROW(StagedFolder(dir / "file" / "report", "--out"), std::runtime_error);
  fs::remove_all(dir);
}

TEST(StagedFolder, AnUnwritableParentFailsBeforeAnyWork) {
  if (::geteuid() == 0) GTEST_SKIP() << "root writes everywhere";
  const fs::path dir = scratch("readonly");
  ::chmod(dir.c_str(), 0500);
  EXPECT_THROW(StagedFolder(dir / "report", "--out"), std::runtime_error);
  ::chmod(dir.c_str(), 0700);
  fs::remove_all(dir);
}
