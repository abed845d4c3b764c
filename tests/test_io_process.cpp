// Programs run without a shell (uslc/io/process.hpp).
#include <gtest/gtest.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>

#include "uslc/io/process.hpp"

namespace fs = std::filesystem;
using uslc::ProgramOutput;
using uslc::ProgramRun;
using uslc::run_program;

TEST(RunProgram, ArgumentsReachTheProgramLiterally) {
  const fs::path marker =
      fs::temp_directory_path() / ("uslc-test-process-" + std::to_string(::getpid()));
  fs::remove(marker);
  ProgramRun run;
  const std::string evil = "a'b\"c $(touch " + marker.string() + ") `touch " + marker.string() +
                           "`; touch " + marker.string() + " | x\nline2 *";
  run.argv = {"printf", "%s", evil};
  const auto r = run_program(run);
  EXPECT_TRUE(r.succeeded()) << r.describe();
  EXPECT_EQ(r.out, evil);
  EXPECT_FALSE(fs::exists(marker));
}

TEST(RunProgram, StdinStdoutStderrAndStatus) {
  ProgramRun run;
  run.argv = {"sh", "-c", "cat; echo oops >&2; exit 3"};
  run.input = std::string(1 << 20, 'x');  // more than a pipe holds: written while read
  const auto r = run_program(run);
  EXPECT_EQ(r.out.size(), std::size_t{1} << 20);
  EXPECT_EQ(r.err, "oops\n");
  EXPECT_FALSE(r.succeeded());
  EXPECT_EQ(r.describe(), "exited with status 3");
}

TEST(RunProgram, WorkingDirectoryAndDiscard) {
  ProgramRun run;
  run.argv = {"pwd"};
  run.working_directory = "/";
  EXPECT_EQ(run_program(run).out, "/\n");
  run.stdout_to = ProgramOutput::discard;
  EXPECT_EQ(run_program(run).out, "");
  run.working_directory = "/no/such/folder";
  EXPECT_THROW(run_program(run), std::runtime_error);
}

TEST(RunProgram, AProgramThatStopsReadingDoesNotKillUs) {
  ProgramRun run;
  run.argv = {"true"};
  run.input = std::string(4 << 20, 'x');  // EPIPE, never SIGPIPE
  EXPECT_TRUE(run_program(run).succeeded());
}

TEST(RunProgram, MissingProgramAndTimeout) {
  ProgramRun run;
  run.argv = {"uslc-no-such-program-anywhere"};
  try {
    run_program(run);
    FAIL() << "no error";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("uslc-no-such-program-anywhere"), std::string::npos);
  }
  run.argv = {"sleep", "30"};
  run.timeout = 0.3;
  const auto start = std::chrono::steady_clock::now();
  const auto r = run_program(run);
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count(), 5.0);
  EXPECT_TRUE(r.timed_out);
  EXPECT_FALSE(r.succeeded());
}
