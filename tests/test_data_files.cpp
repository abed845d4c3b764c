// Data files (tuning/data_files.hpp): found from any working directory, the working directory's
// own first, a missing one named with every place looked in. (The installed layout is tested by
// tests/consumer/run.sh, which installs to a prefix and runs from outside the repository.)
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <stdexcept>
#include <string>

#include "uslc/tuning/data_files.hpp"

namespace fs = std::filesystem;

namespace {

//! Runs the test body in a fresh temporary working directory.
class InTemporaryDirectory : public ::testing::Test {
 protected:
  void SetUp() override {
    previous_ = fs::current_path();
    std::string pattern = (fs::temp_directory_path() / "uslc-data-files-XXXXXX").string();
    ASSERT_NE(mkdtemp(pattern.data()), nullptr);
    dir_ = pattern;
    fs::current_path(dir_);
  }
  void TearDown() override {
    fs::current_path(previous_);
    fs::remove_all(dir_);
  }
  fs::path previous_, dir_;
};

bool same_file(const fs::path& a, const fs::path& b) { return fs::equivalent(a, b); }

}  // namespace

TEST_F(InTemporaryDirectory, TheSourceTreeIsADataDirectoryOfABuildTreeBinary) {
  bool found = false;
  for (const fs::path& d : uslc::data_directories()) found = found || same_file(d, USLC_SOURCE_DIR);
  EXPECT_TRUE(found);
}

TEST_F(InTemporaryDirectory, TheShippedPolicyAndCasesAreFoundFromAnotherDirectory) {
  EXPECT_TRUE(same_file(uslc::shipped_policy_path(),
                        fs::path(USLC_SOURCE_DIR) / "models/uslc-policy.json"));
  EXPECT_TRUE(same_file(uslc::find_data_file("cases/g1-paper.toml"),
                        fs::path(USLC_SOURCE_DIR) / "cases/g1-paper.toml"));
}

TEST_F(InTemporaryDirectory, TheWorkingDirectorysOwnFileComesFirst) {
  fs::create_directories("models");
  std::ofstream("models/uslc-policy.json") << "{}";
  EXPECT_EQ(uslc::find_data_file("models/uslc-policy.json"), fs::path("models/uslc-policy.json"));
  EXPECT_EQ(uslc::shipped_policy_path(), fs::path("models/uslc-policy.json"));
}

TEST_F(InTemporaryDirectory, AMissingFileNamesEveryPlaceLookedIn) {
  try {
    uslc::find_data_file("models/no-such-model.json");
    FAIL() << "no exception";
  } catch (const std::invalid_argument& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("file not found: models/no-such-model.json (looked in ., "),
              std::string::npos)
        << what;
    EXPECT_NE(what.find(USLC_SOURCE_DIR), std::string::npos) << what;
  }
  try {
    uslc::find_data_file("/no/such/file.json");
    FAIL() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_STREQ(e.what(), "file not found: /no/such/file.json (looked in .)");
  }
  EXPECT_THROW(uslc::find_data_file(""), std::invalid_argument);
}
