// Resuming an interrupted run from its plant transcript: the resumed run equals the
// uninterrupted one bitwise and runs only the experiments the record lacks; a record that
// parts from the run is refused where it parts; the transcript reader's refusals.

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "uslc/methods/case_runner.hpp"
#include "uslc/tuning/process_environment.hpp"
#include "uslc/tuning/resumed_environment.hpp"

namespace uslc {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

//! A simulated plant that writes the transcript a plant process would: each request and the
//! response as a peer sends it.
class RecordingEnvironment : public Environment {
 public:
  RecordingEnvironment(SimulatedEnvironment& inner, std::vector<std::string>& lines)
      : inner_(inner), lines_(lines) {}
  StepResponse run(const PidGains& gains) override {
    const int id = ++experiments_;
    lines_.push_back(json{{"t", 0.0}, {"sent", experiment_request(id, gains, settings(), controller())}}.dump());
    StepResponse r = inner_.run(gains);
    lines_.push_back(json{{"t", 0.0},
                          {"received", {{"type", "response"}, {"id", id}, {"t", r.t}, {"y", r.y}, {"u", r.u}}}}
                         .dump());
    return r;
  }
  const ExperimentSettings& settings() const override { return inner_.settings(); }
  const PidSettings& controller() const override { return inner_.controller(); }
  std::string describe() const override { return "recording"; }

 private:
  SimulatedEnvironment& inner_;
  std::vector<std::string>& lines_;
};

TuningCase g1() { return load_case(fs::path(USLC_SOURCE_DIR) / "cases/g1-paper.toml"); }

RunCaseOptions options() {
  RunCaseOptions o;
  o.policy_path = fs::path(USLC_SOURCE_DIR) / "models/uslc-policy.json";
  return o;
}

fs::path write_lines(const std::vector<std::string>& lines, std::size_t count, const char* name) {
  const fs::path file = fs::path(testing::TempDir()) / name;
  std::ofstream out(file, std::ios::trunc);
  for (std::size_t i = 0; i < count && i < lines.size(); ++i) out << lines[i] << "\n";
  return file;
}

struct Uninterrupted {
  TuningResult result;
  std::vector<std::string> transcript;
};

Uninterrupted run_uninterrupted(const TuningCase& tc) {
  Uninterrupted u;
  SimulatedEnvironment sim(make_plant(tc), make_controller(tc), make_experiment(tc));
  RecordingEnvironment recording(sim, u.transcript);
  u.result = run_case_in(recording, tc, options());
  return u;
}

TEST(ResumedEnvironment, ResumedRunEqualsTheUninterruptedOneAndRunsOnlyTheRest) {
  const TuningCase tc = g1();
  const Uninterrupted full = run_uninterrupted(tc);
  ASSERT_GT(full.result.experiments, 8);
  // Interrupted after 7 answered experiments, with the 8th sent but unanswered.
  const fs::path file = write_lines(full.transcript, 2 * 7 + 1, "resume.jsonl");
  const std::vector<RecordedExperiment> record = read_transcript(file);
  ASSERT_EQ(record.size(), 7u);
  int live_runs = 0, done_before_live = -1;
  ResumedEnvironment resumed(record, make_controller(tc), make_experiment(tc), [&](int done) {
    done_before_live = done;
    auto sim = std::make_unique<SimulatedEnvironment>(make_plant(tc), make_controller(tc), make_experiment(tc));
    for (int i = 0; i < done; ++i) sim->run(tc.controller.gains);  // the noise seeds count on
    struct Counting : Environment {
      std::unique_ptr<SimulatedEnvironment> sim;
      int* runs;
      StepResponse run(const PidGains& g) override { ++*runs; return sim->run(g); }
      const ExperimentSettings& settings() const override { return sim->settings(); }
      const PidSettings& controller() const override { return sim->controller(); }
      std::string describe() const override { return "live"; }
    };
    auto live = std::make_unique<Counting>();
    live->sim = std::move(sim);
    live->runs = &live_runs;
    return live;
  });
  const TuningResult again = run_case_in(resumed, tc, options());
  EXPECT_EQ(done_before_live, 7);
  EXPECT_EQ(live_runs, full.result.experiments - 7);
  ASSERT_EQ(again.history.size(), full.result.history.size());
  for (std::size_t i = 0; i < again.history.size(); ++i) {
    EXPECT_EQ(again.history[i].cost, full.result.history[i].cost) << i;
    EXPECT_EQ(again.history[i].gains.kp, full.result.history[i].gains.kp) << i;
  }
  EXPECT_EQ(again.best_gains.kd, full.result.best_gains.kd);
  EXPECT_EQ(again.stop_reason, full.result.stop_reason);
}

TEST(ResumedEnvironment, ARecordOfAnotherRunIsRefusedWhereItParts) {
  TuningCase tc = g1();
  const Uninterrupted full = run_uninterrupted(tc);
  const std::vector<RecordedExperiment> record =
      read_transcript(write_lines(full.transcript, full.transcript.size(), "other.jsonl"));
  tc.controller.gains.kp = 80.0;  // the first request differs
  bool live_made = false;
  ResumedEnvironment resumed(record, make_controller(tc), make_experiment(tc), [&](int) {
    live_made = true;
    return std::unique_ptr<Environment>();
  });
  try {
    run_case_in(resumed, tc, options());
    ADD_FAILURE() << "accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("experiment 1 of this run differs from the record"),
              std::string::npos)
        << e.what();
  }
  EXPECT_FALSE(live_made);
}

TEST(ResumedEnvironment, TranscriptLinesReadBackAsTheSameRecord) {
  const Uninterrupted full = run_uninterrupted(g1());
  const auto record = read_transcript(write_lines(full.transcript, 6, "three.jsonl"));
  const auto again = read_transcript(write_lines(transcript_lines(record), 100, "copy.jsonl"));
  ASSERT_EQ(again.size(), 3u);
  for (std::size_t i = 0; i < 3; ++i) {
    EXPECT_EQ(again[i].request, record[i].request);
    EXPECT_EQ(again[i].reply, record[i].reply);
  }
}

TEST(ReadTranscript, StopsAtAnErrorAndRefusesWhatIsNotATranscript) {
  const std::string sent1 = R"({"t":0,"sent":{"type":"experiment","id":1,"gains":{}}})";
  const std::string reply1 = R"({"t":0,"received":{"type":"response","id":1,"t":[0],"y":[0],"u":[0]}})";
  const std::string hello = R"({"t":0,"sent":{"type":"hello","protocol":1}})";
  EXPECT_EQ(read_transcript(write_lines({hello, sent1, reply1}, 3, "a.jsonl")).size(), 1u);
  const std::string error = R"({"t":0,"error":"the peer crashed"})";
  EXPECT_EQ(read_transcript(write_lines({sent1, error, reply1}, 3, "b.jsonl")).size(), 0u);
  const std::string peer_error = R"({"t":0,"received":{"type":"error","message":"no"}})";
  EXPECT_EQ(read_transcript(write_lines({sent1, peer_error}, 2, "c.jsonl")).size(), 0u);

  // A reply whose type is no string ends the record as an error reply does; a later session
  // (a resumed run's, from its "started" line) continues it with the next id.
  const std::string odd = R"({"t":0,"received":{"type":5}})";
  const std::string started = R"({"t":0,"started":{"argv":["peer"],"pid":1}})";
  const std::string sent2 = R"({"t":0,"sent":{"type":"experiment","id":2,"gains":{}}})";
  const std::string reply2 = R"({"t":0,"received":{"type":"response","id":2,"t":[0],"y":[0],"u":[0]}})";
  EXPECT_EQ(read_transcript(write_lines({sent1, reply1, sent2, odd, sent2, reply2}, 6, "h.jsonl")).size(), 1u);
  EXPECT_EQ(read_transcript(write_lines({sent1, reply1, sent2, error, started, sent2, reply2}, 7, "i.jsonl")).size(), 2u);
  const auto refused = [](const std::vector<std::string>& lines, const char* name,
                          const std::string& expected) {
    try {
      read_transcript(write_lines(lines, lines.size(), name));
      ADD_FAILURE() << name << " accepted";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(expected), std::string::npos) << e.what();
    }
  };
  refused({sent1, reply1, "not json"}, "d.jsonl", "d.jsonl:3: not a transcript entry");
  refused({R"({"sent":{}})"}, "e.jsonl", "e.jsonl:1: not a transcript entry (no \"t\")");
  refused({R"({"t":0,"sent":{"type":"experiment","id":2}})"}, "f.jsonl", "ids must be 1, 2, 3");
  refused({std::string(100, '[')}, "g.jsonl", "g.jsonl:1: not a transcript entry");
  EXPECT_THROW(read_transcript(fs::path(testing::TempDir()) / "no-such.jsonl"), std::invalid_argument);
}

}  // namespace
}  // namespace uslc
