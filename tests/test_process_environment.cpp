// ProcessEnvironment: experiments in an external program over JSON lines (docs/PROTOCOL.md),
// against the example plant peer (examples/plant_process.cpp) and small scripted peers.

#include <gtest/gtest.h>
#include <signal.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "uslc/plant/transfer_function.hpp"
#include "uslc/tuning/environment.hpp"
#include "uslc/tuning/process_environment.hpp"

namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using uslc::ExperimentSettings;
using uslc::PidGains;
using uslc::PidSettings;
using uslc::ProcessEnvironment;
using uslc::ProcessOptions;
using uslc::StepResponse;

#ifdef USLC_PLANT_PROCESS
const char* const kPeer = USLC_PLANT_PROCESS;
#else
const char* const kPeer = nullptr;
#endif

#define REQUIRE_PEER() \
  if (kPeer == nullptr) GTEST_SKIP() << "the example plant peer is not built (USLC_BUILD_EXAMPLES)"

const char* const kG1 = "8/(s^2+0.878*s+21.5)";

ExperimentSettings g1_settings() {
  ExperimentSettings s;
  s.duration = 1.0;
  s.sample_time = 1e-3;
  return s;
}

ProcessOptions peer_options(std::vector<std::string> extra = {}) {
  ProcessOptions o;
  o.argv = {kPeer};
  o.argv.insert(o.argv.end(), extra.begin(), extra.end());
  return o;
}

//! A fresh folder per test.
fs::path scratch(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() /
                       ("uslc-process-" + std::to_string(::getpid()) + "-" + name);
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

std::vector<json> read_log(const fs::path& path) {
  std::ifstream in(path);
  std::vector<json> lines;
  std::string line;
  while (std::getline(in, line)) lines.push_back(json::parse(line));  // every line is JSON
  return lines;
}

//! How many log records are messages `direction` ("sent"/"received") of the given type.
int count_messages(const std::vector<json>& log, const std::string& direction,
                   const std::string& type) {
  int n = 0;
  for (const json& j : log)
    if (j.contains(direction) && j[direction].value("type", "") == type) ++n;
  return n;
}

void expect_same_response(const StepResponse& a, const StepResponse& b) {
  ASSERT_EQ(a.t.size(), b.t.size());
  EXPECT_EQ(a.diverged, b.diverged);
  EXPECT_EQ(a.duration, b.duration);
  EXPECT_EQ(a.t0, b.t0);
  EXPECT_EQ(a.amplitude, b.amplitude);
  for (std::size_t k = 0; k < a.t.size(); ++k) {
    ASSERT_NEAR(a.t[k], b.t[k], 1e-12) << k;
    ASSERT_NEAR(a.r[k], b.r[k], 1e-12) << k;
    if (std::isfinite(b.y[k])) {
      ASSERT_NEAR(a.y[k], b.y[k], 1e-12 * std::max(1.0, std::abs(b.y[k]))) << k;
      ASSERT_NEAR(a.e[k], b.e[k], 1e-12 * std::max(1.0, std::abs(b.e[k]))) << k;
    } else {
      ASSERT_FALSE(std::isfinite(a.y[k])) << k;
    }
    ASSERT_NEAR(a.u[k], b.u[k], 1e-12 * std::max(1.0, std::abs(b.u[k]))) << k;
  }
}

//! Runs body and returns the message of the std::runtime_error it must throw.
template <typename Body>
std::string runtime_error_of(Body body) {
  try {
    body();
  } catch (const std::runtime_error& e) {
    return e.what();
  }
  ADD_FAILURE() << "no std::runtime_error";
  return "";
}

TEST(ProcessEnvironment, ResponsesEqualTheSimulatedEnvironment) {
  REQUIRE_PEER();
  const PidSettings pid;
  const uslc::Plant plant(uslc::parse_transfer_function(kG1));
  const std::vector<PidGains> gains = {{90, 3, 1, 100}, {90, 10, 10, 100}, {10, 1, 1, 100},
                                       {32.17, 18.6, 12.36, 11320}};
  ExperimentSettings s = g1_settings();
  uslc::SimulatedEnvironment simulated(plant, pid, s);
  ProcessEnvironment process(peer_options(), pid, s);
  EXPECT_EQ(process.peer_name(), "uslc example plant");
  EXPECT_NE(process.describe().find("uslc example plant"), std::string::npos);
  for (const PidGains& g : gains) expect_same_response(process.run(g), simulated.run(g));
  EXPECT_EQ(process.experiments(), 4);
}

TEST(ProcessEnvironment, DiscreteNoisyLimitedLoopEqualsTheSimulatedEnvironment) {
  REQUIRE_PEER();
  // Noise gets the same per-experiment seed, limits and a step time t0 > 0 pass through.
  PidSettings pid;
  pid.u_min = -20.0;
  pid.u_max = 60.0;
  pid.anti_windup = uslc::AntiWindup::back_calculation;
  ExperimentSettings s = g1_settings();
  s.mode = uslc::ControllerMode::discrete;
  s.t0 = 0.1;
  s.amplitude = 2.0;
  s.noise_std = 0.01;
  s.noise_seed = 7;
  s.disturbance = 0.3;
  s.disturbance_time = 0.6;
  const uslc::Plant plant(uslc::parse_transfer_function(kG1));
  uslc::SimulatedEnvironment simulated(plant, pid, s);
  ProcessEnvironment process(peer_options(), pid, s);
  for (int i = 0; i < 3; ++i) {
    const PidGains g{90.0 - 20 * i, 3.0 + i, 1.0, 100};
    expect_same_response(process.run(g), simulated.run(g));
  }
}

TEST(ProcessEnvironment, DivergingResponseIsReturnedAsDiverged) {
  REQUIRE_PEER();
  const PidSettings pid;
  const ExperimentSettings s = g1_settings();
  const uslc::Plant plant(uslc::parse_transfer_function(kG1));
  uslc::SimulatedEnvironment simulated(plant, pid, s);
  ProcessEnvironment process(peer_options(), pid, s);
  const PidGains unstable{-500, -300, 0, 100};
  const StepResponse a = process.run(unstable);
  EXPECT_TRUE(a.diverged);
  expect_same_response(a, simulated.run(unstable));
  EXPECT_TRUE(process.running());  // a diverged response is not a failure of the peer
  expect_same_response(process.run({90, 3, 1, 100}), simulated.run({90, 3, 1, 100}));
}

TEST(ProcessEnvironment, CrashNamesTheExitStatusAndTheExperiment) {
  REQUIRE_PEER();
  const fs::path dir = scratch("crash");
  ProcessOptions o = peer_options({"--crash-after", "3"});
  o.log = dir / "transcript.jsonl";
  ProcessEnvironment env(o, PidSettings{}, g1_settings());
  for (int i = 0; i < 3; ++i) EXPECT_FALSE(env.run({90, 3, 1, 100}).t.empty());
  const std::string message = runtime_error_of([&] { env.run({90, 3, 1, 100}); });
  EXPECT_NE(message.find("exited with status 3 before answering experiment 4"), std::string::npos)
      << message;
  EXPECT_NE(message.find(kPeer), std::string::npos) << message;
  EXPECT_FALSE(env.running());
  EXPECT_EQ(env.pid(), -1);
  // Later experiments fail at once, naming the first failure.
  const std::string later = runtime_error_of([&] { env.run({90, 3, 1, 100}); });
  EXPECT_NE(later.find("experiment 5"), std::string::npos) << later;
  EXPECT_NE(later.find("status 3"), std::string::npos) << later;
  // No lost log: every line up to the failure, flushed as it went.
  const std::vector<json> log = read_log(o.log);
  EXPECT_EQ(count_messages(log, "sent", "hello"), 1);
  EXPECT_EQ(count_messages(log, "received", "hello"), 1);
  EXPECT_EQ(count_messages(log, "sent", "experiment"), 4);
  EXPECT_EQ(count_messages(log, "received", "response"), 3);
  ASSERT_FALSE(log.empty());
  EXPECT_TRUE(log.front().contains("started"));
  bool error_logged = false;
  for (const json& j : log)
    if (j.contains("error") && j["error"].get<std::string>() == message) error_logged = true;
  EXPECT_TRUE(error_logged);
  // The memory transcript has the same lines.
  std::ifstream in(o.log);
  std::vector<std::string> file_lines;
  for (std::string line; std::getline(in, line);) file_lines.push_back(line);
  EXPECT_EQ(file_lines, env.transcript());
  fs::remove_all(dir);
}

TEST(ProcessEnvironment, HangIsStoppedAfterTheTimeout) {
  REQUIRE_PEER();
  const fs::path dir = scratch("hang");
  ProcessOptions o = peer_options({"--hang-after", "1"});
  o.timeout = 1.0;
  o.exit_timeout = 0.5;
  o.log = dir / "transcript.jsonl";
  ProcessEnvironment env(o, PidSettings{}, g1_settings());
  const int pid = env.pid();
  EXPECT_FALSE(env.run({90, 3, 1, 100}).t.empty());
  const auto start = std::chrono::steady_clock::now();
  const std::string message = runtime_error_of([&] { env.run({90, 3, 1, 100}); });
  const double waited =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  EXPECT_NE(message.find("did not answer experiment 2 within 1 s (timeout)"), std::string::npos)
      << message;
  EXPECT_GE(waited, 0.99);
  EXPECT_LT(waited, 5.0);
  EXPECT_EQ(::kill(pid, 0), -1);  // stopped and reaped
  const std::vector<json> log = read_log(o.log);
  EXPECT_EQ(count_messages(log, "sent", "experiment"), 2);
  EXPECT_EQ(count_messages(log, "received", "response"), 1);
  fs::remove_all(dir);
}

TEST(ProcessEnvironment, GarbageIsQuoted) {
  REQUIRE_PEER();
  const fs::path dir = scratch("garbage");
  ProcessOptions o = peer_options({"--garbage-after", "2"});
  o.log = dir / "transcript.jsonl";
  ProcessEnvironment env(o, PidSettings{}, g1_settings());
  env.run({90, 3, 1, 100});
  env.run({90, 3, 1, 100});
  const std::string message = runtime_error_of([&] { env.run({90, 3, 1, 100}); });
  EXPECT_NE(message.find("answered experiment 3 with a line that is not JSON: "
                         "'this is not JSON {{{ but a plant that lost its mind'"),
            std::string::npos)
      << message;
  EXPECT_FALSE(env.running());
  const std::vector<json> log = read_log(o.log);
  EXPECT_EQ(count_messages(log, "received", "response"), 2);
  bool garbage_logged = false;
  for (const json& j : log)
    if (j.contains("received_invalid")) garbage_logged = true;
  EXPECT_TRUE(garbage_logged);
  fs::remove_all(dir);
}

TEST(ProcessEnvironment, ErrorReplyThrowsButKeepsThePeer) {
  REQUIRE_PEER();
  ProcessEnvironment env(peer_options({"--error-after", "1"}), PidSettings{}, g1_settings());
  env.run({90, 3, 1, 100});
  const std::string message = runtime_error_of([&] { env.run({90, 3, 1, 100}); });
  EXPECT_NE(message.find("reported an error for experiment 2: sensor offline"), std::string::npos)
      << message;
  EXPECT_TRUE(env.running());
  EXPECT_FALSE(env.run({90, 3, 1, 100}).t.empty());
  EXPECT_EQ(env.experiments(), 3);
}

TEST(ProcessEnvironment, NonexistentProgram) {
  ProcessOptions o;
  o.argv = {"/nonexistent/uslc-no-such-plant", "--flag"};
  const std::string a =
      runtime_error_of([&] { ProcessEnvironment env(o, PidSettings{}, g1_settings()); });
  EXPECT_NE(a.find("cannot start plant process '/nonexistent/uslc-no-such-plant --flag': "
                   "No such file or directory"),
            std::string::npos)
      << a;
  o.argv = {"uslc-no-such-plant-in-path"};
  const std::string b =
      runtime_error_of([&] { ProcessEnvironment env(o, PidSettings{}, g1_settings()); });
  EXPECT_NE(b.find("No such file or directory"), std::string::npos) << b;
}

TEST(ProcessEnvironment, InvalidOptions) {
  ProcessOptions o;
  EXPECT_THROW(ProcessEnvironment(o, PidSettings{}, g1_settings()), std::invalid_argument);
  o.argv = {"true"};
  o.timeout = 0.0;
  EXPECT_THROW(ProcessEnvironment(o, PidSettings{}, g1_settings()), std::invalid_argument);
}

TEST(ProcessEnvironment, PeerThatExitsAtOnceFailsTheHandshake) {
  // It may exit before or after uslc writes its hello: either way no SIGPIPE kills the test,
  // and the error names the exit status.
  for (int i = 0; i < 20; ++i) {
    ProcessOptions o;
    o.argv = {"/bin/sh", "-c", "exit 5"};
    const std::string message =
        runtime_error_of([&] { ProcessEnvironment env(o, PidSettings{}, g1_settings()); });
    ASSERT_NE(message.find("exited with status 5 before answering hello"), std::string::npos)
        << message;
  }
}

TEST(ProcessEnvironment, WrongProtocolVersion) {
  REQUIRE_PEER();
  for (const char* version : {"0", "3"}) {
    const std::string message = runtime_error_of(
        [&] { ProcessEnvironment env(peer_options({"--protocol", version}), PidSettings{}, g1_settings()); });
    EXPECT_NE(message.find(std::string("speaks protocol ") + version + ", uslc speaks protocols 1 to 2"),
              std::string::npos)
        << message;
  }
}

// --- protocol 2: the request carries the bounds, the peer stops itself ---------------------------

//! |u| at most 60 (G1's PID kicks to 190 at the step): every experiment crosses at once.
uslc::SafetyLimits tight_effort() {
  uslc::SafetyLimits l;
  l.max_abs_u = 60.0;
  l.persistence = 3;
  return l;
}

//! The last experiment request of the transcript.
json last_request(const ProcessEnvironment& process) {
  const std::vector<std::string>& log = process.transcript();
  for (auto line = log.rbegin(); line != log.rend(); ++line) {
    const json entry = json::parse(*line);
    if (entry.contains("sent") && entry["sent"].value("type", "") == "experiment") return entry["sent"];
  }
  ADD_FAILURE() << "no experiment request";
  return {};
}

TEST(ProcessEnvironment, Protocol2PeerStopsAtABoundAsTheSimulationDoes) {
  REQUIRE_PEER();
  const PidSettings pid;
  const ExperimentSettings s = g1_settings();
  uslc::SimulatedEnvironment simulated(uslc::Plant(uslc::parse_transfer_function(kG1)), pid, s);
  std::vector<std::string> warnings;
  ProcessOptions o = peer_options();
  o.warn = [&](const std::string& w) { warnings.push_back(w); };
  ProcessEnvironment process(o, pid, s);
  EXPECT_EQ(process.protocol(), 2);
  EXPECT_TRUE(warnings.empty());
  process.set_abort_limits(tight_effort());
  simulated.set_abort_limits(tight_effort());
  const StepResponse a = process.run({90, 3, 1, 100}), b = simulated.run({90, 3, 1, 100});
  EXPECT_TRUE(a.aborted);
  EXPECT_EQ(a.t.size(), 3u);  // the 3 samples that confirmed the crossing, from the step on
  EXPECT_EQ(a.aborted, b.aborted);
  expect_same_response(a, b);
  // The request carried the bounds and the peer's fallback gains.
  const json request = last_request(process);
  EXPECT_EQ(request["safety"]["max_abs_u"], 60.0);
  EXPECT_TRUE(request["safety"]["y_max"].is_null());
  EXPECT_EQ(request["safety"]["persistence"], 3);
  EXPECT_EQ(request["safety"]["safe_gains"]["kp"], pid.gains.kp);
}

TEST(ProcessEnvironment, Protocol1PeerRunsWholeAndIsWarnedAboutOnce) {
  REQUIRE_PEER();
  std::vector<std::string> warnings;
  ProcessOptions o = peer_options({"--protocol", "1"});
  o.warn = [&](const std::string& w) { warnings.push_back(w); };
  ProcessEnvironment process(o, PidSettings{}, g1_settings());
  EXPECT_EQ(process.protocol(), 1);
  process.set_abort_limits(tight_effort());
  const StepResponse a = process.run({90, 3, 1, 100});
  process.run({90, 3, 1, 100});
  EXPECT_FALSE(a.aborted);
  EXPECT_EQ(a.t.size(), uslc::requested_samples(g1_settings()));
  ASSERT_EQ(warnings.size(), 1u);
  EXPECT_NE(warnings[0].find("speaks protocol 1: it cannot stop an experiment at a safety bound"),
            std::string::npos)
      << warnings[0];
  // A version 1 request carries no bounds.
  EXPECT_FALSE(last_request(process).contains("safety"));
}

TEST(ProcessEnvironment, AnAbortThatCrossedNoBoundIsALie) {
  REQUIRE_PEER();
  ProcessEnvironment process(peer_options({"--lie-after", "1"}), PidSettings{}, g1_settings());
  uslc::SafetyLimits loose;
  loose.max_abs_u = 1e4;
  process.set_abort_limits(loose);
  EXPECT_FALSE(process.run({90, 3, 1, 100}).aborted);
  const std::string message = runtime_error_of([&] { process.run({90, 3, 1, 100}); });
  EXPECT_NE(message.find("sent an invalid reply to experiment 2: it says \"aborted\", but its last 3 "
                         "samples do not lie past a bound"),
            std::string::npos)
      << message;
  EXPECT_NE(message.find("the peer lied"), std::string::npos) << message;
  EXPECT_FALSE(process.running());
}

// A relay test runs in a peer whose hello offers it, and equals the simulation's; the request
// carries "relay" (and only this request); a version 1 peer offers none and is refused it.
TEST(ProcessEnvironment, RelayTestEqualsTheSimulationWhereThePeerOffersIt) {
  REQUIRE_PEER();
  const PidSettings pid;
  const ExperimentSettings closed = g1_settings();
  ExperimentSettings relay = closed;
  relay.amplitude = 0.0;
  relay.relay_amplitude = 0.5;
  relay.relay_hysteresis = 0.01;
  relay.duration = 5.0;
  relay.sample_time = 0.0025;
  relay.divergence_limit = 10.0;
  ProcessEnvironment process(peer_options(), pid, closed);
  ASSERT_TRUE(process.runs_relay_tests());
  const StepResponse a = process.run_relay_test(0.5, 0.01, 5.0, 0.0025, 10.0);
  uslc::SimulatedEnvironment simulated(uslc::Plant(uslc::parse_transfer_function(kG1)), pid, relay);
  expect_same_response(a, simulated.run(pid.gains));
  EXPECT_EQ(last_request(process)["settings"]["relay"]["hysteresis"].get<double>(), 0.01);
  process.run({90, 3, 1, 100});
  EXPECT_FALSE(last_request(process)["settings"].contains("relay"));
  EXPECT_THROW(process.run_relay_test(0.0, 0.01, 5.0, 0.0025, 10.0), std::invalid_argument);
  ProcessEnvironment old(peer_options({"--protocol", "1"}), pid, closed);
  EXPECT_FALSE(old.runs_relay_tests());
  EXPECT_THROW(old.run_relay_test(0.5, 0.01, 5.0, 0.0025, 10.0), std::invalid_argument);
  EXPECT_EQ(old.experiments(), 0);
}

TEST(ProcessEnvironment, OpenLoopStepEqualsTheSimulationAndStopsAtABound) {
  REQUIRE_PEER();
  const PidSettings pid;
  const ExperimentSettings closed = g1_settings();
  ExperimentSettings open = closed;
  open.open_loop = true;
  open.amplitude = 0.5;
  open.duration = 20.0;  // G1 is lightly damped (zeta 0.095): 20 s to settle within 1e-4
  const uslc::Plant plant(uslc::parse_transfer_function(kG1));
  ProcessEnvironment process(peer_options(), pid, closed);
  uslc::SimulatedEnvironment simulated(plant, pid, open);
  const StepResponse a = process.run_open_loop_step(0.5, 20.0);
  expect_same_response(a, simulated.run(pid.gains));
  EXPECT_EQ(a.u.back(), 0.5);  // the input step itself
  EXPECT_NEAR(a.y.back(), 0.5 * 8.0 / 21.5, 1e-3);  // the static gain G(0) = 8/21.5
  EXPECT_TRUE(last_request(process)["settings"]["open_loop"].get<bool>());
  // Under protocol 2 the bounds apply: y stops at 0.1, as in the simulation.
  uslc::SafetyLimits bound;
  bound.y_max = 0.1;
  process.set_abort_limits(bound);
  simulated.set_abort_limits(bound);
  const StepResponse stopped = process.run_open_loop_step(0.5, 20.0);
  EXPECT_TRUE(stopped.aborted);
  expect_same_response(stopped, simulated.run(pid.gains));
  EXPECT_LT(stopped.t.size(), a.t.size());
  // The settings are the closed loop's again.
  process.set_abort_limits({});
  EXPECT_FALSE(process.settings().open_loop);
  EXPECT_EQ(process.run({90, 3, 1, 100}).t.size(), uslc::requested_samples(closed));
  EXPECT_EQ(process.experiments(), 3);
  EXPECT_THROW(process.run_open_loop_step(0.0, 2.0), std::invalid_argument);
  EXPECT_THROW(process.run_open_loop_step(1.0, -1.0), std::invalid_argument);
}

TEST(ProcessEnvironment, FirstIdContinuesARecord) {
  REQUIRE_PEER();
  ProcessOptions o = peer_options();
  o.first_id = 5;
  ProcessEnvironment process(o, PidSettings{}, g1_settings());
  process.run({90, 3, 1, 100});
  EXPECT_EQ(process.experiments(), 1);
  EXPECT_NE(process.transcript().back().find("\"id\":5"), std::string::npos) << process.transcript().back();
  o.first_id = 0;
  EXPECT_THROW(o.validate(), std::invalid_argument);
}

TEST(ProcessEnvironment, EchoIsNotAPlant) {
  // cat echoes the hello (a valid hello without a name), then the request itself.
  ProcessOptions o;
  o.argv = {"cat"};
  ProcessEnvironment env(o, PidSettings{}, g1_settings());
  EXPECT_EQ(env.peer_name(), "");
  const std::string message = runtime_error_of([&] { env.run({1, 0, 0, 100}); });
  EXPECT_NE(message.find("invalid reply to experiment 1: unexpected message type \"experiment\""),
            std::string::npos)
      << message;
}

//! A scripted peer: says hello, then answers the first request with `reply` and waits.
ProcessOptions scripted(const std::string& reply) {
  ProcessOptions o;
  o.argv = {"/bin/sh", "-c",
            "read line; echo '{\"type\":\"hello\",\"protocol\":1,\"name\":\"script\"}'; read line; "
            "echo '" + reply + "'; read line; exit 0"};
  o.timeout = 5.0;
  return o;
}

TEST(ProcessEnvironment, RepliesThatBreakTheProtocol) {
  const std::vector<std::pair<std::string, std::string>> cases = {
      {R"({"type":"response","id":1,"t":[0,0],"y":[0,0],"u":[0,0]})",
       "t is not strictly increasing at t[1]"},
      {R"({"type":"response","id":2,"t":[0,1],"y":[0,0],"u":[0,0]})", "id 2 does not match 1"},
      {R"({"type":"response","id":1,"t":[0,1],"y":[0],"u":[0,0]})",
       "t, y and u differ in length (2, 1, 2)"},
      {R"({"type":"response","id":1,"t":[0,null],"y":[0,0],"u":[0,0]})", "\"t\"[1] is null"},
      {R"({"type":"response","id":1,"t":[0,1],"y":[0,"x"],"u":[0,0]})",
       "\"y\"[1] is not a number"},
      {R"({"type":"response","id":1,"y":[0,0],"u":[0,0]})", "no \"t\" array"},
      {R"({"type":"response","id":1,"t":[],"y":[],"u":[]})", "no samples"},
      {R"({"type":"response","id":1,"t":[0.5,1],"y":[0,0],"u":[0,0]})",
       "is after the step t0"},
      {R"({"type":"response","id":1,"t":[0,1],"y":[0,0],"u":[0,0],"diverged":1})",
       "\"diverged\" is not a boolean"},
      {R"([1,2,3])", "not a message (no \"type\")"},
      {R"({"type":"surprise","id":1})", "unexpected message type \"surprise\""},
  };
  for (const auto& [reply, expected] : cases) {
    ProcessEnvironment env(scripted(reply), PidSettings{}, g1_settings());
    EXPECT_EQ(env.peer_name(), "script");
    const std::string message = runtime_error_of([&] { env.run({1, 0, 0, 100}); });
    EXPECT_NE(message.find(expected), std::string::npos) << reply << "\n" << message;
    EXPECT_FALSE(env.running());
  }
}

TEST(ProcessEnvironment, NullSamplesMarkTheResponseDiverged) {
  // Samples after the first non-finite one are dropped, as run_step_experiment stops there.
  ProcessEnvironment env(
      scripted(R"({"type":"response","id":1,"t":[0,0.5,1,1.5],"y":[0,2,null,3],"u":[1,1,1,1]})"),
      PidSettings{}, g1_settings());
  const StepResponse r = env.run({1, 0, 0, 100});
  EXPECT_TRUE(r.diverged);
  ASSERT_EQ(r.t.size(), 3u);
  EXPECT_TRUE(std::isnan(r.y[2]));
  EXPECT_EQ(r.r, (std::vector<double>{1, 1, 1}));
  EXPECT_EQ(r.e[1], -1.0);
  // A peer's diverged flag is kept; a huge y is divergence too.
  ProcessEnvironment huge(
      scripted(R"({"type":"response","id":1,"t":[0,0.5,1],"y":[0,2e7,3],"u":[1,1,1]})"),
      PidSettings{}, g1_settings());
  const StepResponse h = huge.run({1, 0, 0, 100});
  EXPECT_TRUE(h.diverged);
  EXPECT_EQ(h.t.size(), 2u);
  ProcessEnvironment flagged(
      scripted(R"({"type":"response","id":1,"t":[0,0.5],"y":[0,0.1],"u":[1,1],"diverged":true})"),
      PidSettings{}, g1_settings());
  EXPECT_TRUE(flagged.run({1, 0, 0, 100}).diverged);
}

TEST(ProcessEnvironment, LineLongerThanTheLimit) {
  REQUIRE_PEER();
  ProcessOptions o = peer_options();
  o.max_line_bytes = 4096;  // a 1 s response at 1 ms is ~60 kB
  ProcessEnvironment env(o, PidSettings{}, g1_settings());
  const std::string message = runtime_error_of([&] { env.run({90, 3, 1, 100}); });
  EXPECT_NE(message.find("sent a line longer than 4096 bytes while answering experiment 1"),
            std::string::npos)
      << message;
}

TEST(ProcessEnvironment, StderrLogAndOrderlyExit) {
  REQUIRE_PEER();
  const fs::path dir = scratch("stderr");
  ProcessOptions o = peer_options();
  o.stderr_log = dir / "peer.stderr";
  o.log = dir / "transcript.jsonl";
  int pid = -1;
  {
    ProcessEnvironment env(o, PidSettings{}, g1_settings());
    pid = env.pid();
    EXPECT_GT(pid, 0);
    env.run({90, 3, 1, 100});
  }
  EXPECT_EQ(::kill(pid, 0), -1);  // reaped
  std::ifstream in(o.stderr_log);
  std::stringstream text;
  text << in.rdbuf();
  EXPECT_NE(text.str().find("uslc_plant_process: simulating"), std::string::npos) << text.str();
  const std::vector<json> log = read_log(o.log);
  EXPECT_EQ(count_messages(log, "sent", "bye"), 1);
  ASSERT_FALSE(log.empty());
  EXPECT_EQ(log.back().value("exit", ""), "exited with status 0");
  fs::remove_all(dir);
}

TEST(ProcessEnvironment, PythonPeerFromTheProtocolDocument) {
  // The example peer in docs/PROTOCOL.md works as written.
  if (!fs::exists("/usr/bin/python3")) GTEST_SKIP() << "no python3";
  std::ifstream in(fs::path(USLC_SOURCE_DIR) / "docs" / "PROTOCOL.md");
  ASSERT_TRUE(in) << "docs/PROTOCOL.md";
  std::stringstream all;
  all << in.rdbuf();
  const std::string doc = all.str();
  const std::string marker = "```python\n";
  const std::size_t begin = doc.find(marker);
  ASSERT_NE(begin, std::string::npos);
  const std::size_t end = doc.find("```", begin + marker.size());
  ASSERT_NE(end, std::string::npos);
  const fs::path dir = scratch("python");
  const fs::path script = dir / "first_order_peer.py";
  std::ofstream(script) << doc.substr(begin + marker.size(), end - begin - marker.size());
  ProcessOptions o;
  o.argv = {"/usr/bin/python3", script.string()};
  ExperimentSettings s;
  s.duration = 5.0;
  s.sample_time = 0.01;
  ProcessEnvironment env(o, PidSettings{}, s);
  EXPECT_EQ(env.peer_name(), "first-order plant (python)");
  // P control of 1/(s+1) with Kp = 4: y -> 0.8, time constant 0.2 s (Euler at 1 ms inside).
  const StepResponse r = env.run({4.0, 0.0, 0.0, 100.0});
  ASSERT_EQ(r.t.size(), 501u);
  EXPECT_FALSE(r.diverged);
  EXPECT_NEAR(r.y.back(), 0.8, 1e-3);
  EXPECT_NEAR(r.y[20], 0.8 * (1.0 - std::exp(-1.0)), 5e-3);
  fs::remove_all(dir);
}

// One reply line, without a peer: every kind of answer, and the response as run() returns it.
TEST(ExperimentReply, ParsesOneLine) {
  using Kind = uslc::ExperimentReply::Kind;
  ExperimentSettings s;
  s.t0 = 0.0;
  s.amplitude = 2.0;
  s.sample_time = 0.1;
  const auto parse = [&](const std::string& line) { return uslc::parse_experiment_reply(line, 3, s); };
  const uslc::ExperimentReply ok =
      parse(R"({"type":"response","id":3,"t":[0,0.1,0.2],"y":[0,1,null],"u":[4,3,2]})");
  ASSERT_EQ(ok.kind, Kind::response) << ok.problem;
  EXPECT_EQ(ok.response.t.size(), 3u);  // cut at the null y, marked diverged
  EXPECT_TRUE(ok.response.diverged);
  EXPECT_EQ(ok.response.r[0], 2.0);
  EXPECT_EQ(ok.response.e[1], 1.0);
  EXPECT_EQ(parse("{{ not json").kind, Kind::not_json);
  EXPECT_EQ(parse(R"({"id":3})").kind, Kind::not_message);
  const uslc::ExperimentReply error = parse(R"({"type":"error","id":3,"message":"sensor offline"})");
  EXPECT_EQ(error.kind, Kind::peer_error);
  EXPECT_EQ(error.problem, "sensor offline");
  const std::pair<std::string, std::string> invalid[] = {
      {R"({"type":"response","id":4,"t":[0],"y":[0],"u":[0]})", "id 4 does not match 3"},
      {R"({"type":"response","t":[0],"y":[0],"u":[0]})", "no \"id\""},
      {R"({"type":"hello","id":3})", "unexpected message type \"hello\""},
      {R"({"type":"response","id":3,"t":[0,0],"y":[0,0],"u":[0,0]})", "t is not strictly increasing at t[1]"},
      {R"({"type":"response","id":3,"t":[0,1],"y":[0],"u":[0,0]})", "t, y and u differ in length (2, 1, 2)"},
      {R"({"type":"response","id":3,"t":[],"y":[],"u":[]})", "no samples"},
  };
  // Found by fuzzing by hand: a deeply nested "id" overflowed the stack when quoted.
  const std::string deep = std::string(100000, '[') + std::string(100000, ']');
  const uslc::ExperimentReply nested = parse(R"({"type":"response","id":)" + deep + "}");
  EXPECT_EQ(nested.kind, Kind::invalid);
  EXPECT_EQ(nested.problem, "JSON nested deeper than 64 levels");
  for (const auto& [line, problem] : invalid) {
    const uslc::ExperimentReply r = parse(line);
    EXPECT_EQ(r.kind, Kind::invalid) << line;
    EXPECT_EQ(r.problem, problem) << line;
  }
}

TEST(ExperimentReply, AnAbortedReplyMustEndPastABound) {
  using Kind = uslc::ExperimentReply::Kind;
  ExperimentSettings s;
  s.sample_time = 0.1;
  uslc::SafetyLimits l;
  l.y_max = 1.0;
  l.persistence = 2;
  const std::string crossed = R"({"type":"response","id":1,"t":[0,0.1,0.2,0.3],"y":[0,0.5,1.5,1.6],"u":[1,1,1,1],"aborted":true})";
  const uslc::ExperimentReply ok = uslc::parse_experiment_reply(crossed, 1, s, &l);
  ASSERT_EQ(ok.kind, Kind::response) << ok.problem;
  EXPECT_TRUE(ok.response.aborted);
  // Protocol 1: the key is not part of it, and ignored.
  EXPECT_FALSE(uslc::parse_experiment_reply(crossed, 1, s).response.aborted);
  // The last 2 samples must both lie past: 1.6 alone is not a crossing.
  const uslc::ExperimentReply lie = uslc::parse_experiment_reply(
      R"({"type":"response","id":1,"t":[0,0.1,0.2],"y":[0,0.5,1.6],"u":[1,1,1],"aborted":true})", 1, s, &l);
  EXPECT_EQ(lie.kind, Kind::invalid);
  EXPECT_NE(lie.problem.find("the peer lied"), std::string::npos) << lie.problem;
  const uslc::ExperimentReply not_bool = uslc::parse_experiment_reply(
      R"({"type":"response","id":1,"t":[0,0.1],"y":[0,0.5],"u":[1,1],"aborted":"yes"})", 1, s, &l);
  EXPECT_EQ(not_bool.problem, "\"aborted\" is not a boolean");
  const uslc::ExperimentReply not_aborted = uslc::parse_experiment_reply(
      R"({"type":"response","id":1,"t":[0,0.1],"y":[0,0.5],"u":[1,1],"aborted":false})", 1, s, &l);
  ASSERT_EQ(not_aborted.kind, Kind::response);
  EXPECT_FALSE(not_aborted.response.aborted);
}

}  // namespace

// --- replies held to the request (docs/PROTOCOL.md, "response") -------------------------------

//! 4 samples asked: 3 ms at 1 ms.
ExperimentSettings four_samples() {
  ExperimentSettings s;
  s.duration = 0.003;
  s.sample_time = 1e-3;
  return s;
}

//! A scripted peer whose answer to the first request is printed by the shell command `reply`.
ProcessOptions scripted_command(const std::string& reply) {
  ProcessOptions o;
  o.argv = {
      "/bin/sh", "-c",
      "read line; echo '{\"type\":\"hello\",\"protocol\":1,\"name\":\"script\"}'; read line; " +
          reply + "; read line; exit 0"};
  o.timeout = 5.0;
  return o;
}

TEST(ProcessEnvironment, MoreSamplesThanAskedAreRefused) {
  ProcessEnvironment env(
      scripted(R"({"type":"response","id":1,"t":[0,1,2,3,4],"y":[0,0,0,0,0],"u":[0,0,0,0,0]})"),
      PidSettings{}, four_samples());
  const std::string message = runtime_error_of([&] { env.run({1, 0, 0, 100}); });
  EXPECT_NE(message.find("experiment 1"), std::string::npos) << message;
  EXPECT_NE(message.find("plant process '/bin/sh"), std::string::npos) << message;
  EXPECT_NE(message.find("t has 5 samples, more than the 4 asked for"), std::string::npos)
      << message;
}

TEST(ProcessEnvironment, EndlessLineIsRefusedAtTheBoundOfTheSamplesAsked) {
  // The peer never ends its line: uslc stops reading at 64 KiB + 192 bytes per sample asked,
  // long before the 5 s timeout or the 256 MiB line limit.
  const auto start = std::chrono::steady_clock::now();
  ProcessEnvironment env(
      scripted_command(R"(printf '{"type":"response","id":1,"t":['; yes '0,' | tr -d '\n')"),
      PidSettings{}, four_samples());
  const std::string message = runtime_error_of([&] { env.run({1, 0, 0, 100}); });
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  EXPECT_NE(message.find("sent a line longer than 66304 bytes while answering experiment 1"),
            std::string::npos)
      << message;
  EXPECT_LT(seconds, 4.0);
}

TEST(ProcessEnvironment, OneSampleIsRefusedTwoAreAccepted) {
  // docs/PROTOCOL.md: at least two samples (the step indicators need two).
  ProcessEnvironment one(scripted(R"({"type":"response","id":1,"t":[0],"y":[0.25],"u":[1]})"),
                         PidSettings{}, four_samples());
  const std::string message = runtime_error_of([&] { one.run({1, 0, 0, 100}); });
  EXPECT_NE(message.find("experiment 1: 1 sample: at least 2 are needed"), std::string::npos)
      << message;
  ProcessEnvironment two(
      scripted(R"({"type":"response","id":1,"t":[0,1e-3],"y":[0.25,0.5],"u":[1,1]})"),
      PidSettings{}, four_samples());
  const StepResponse r = two.run({1, 0, 0, 100});
  ASSERT_EQ(r.t.size(), 2u);
  EXPECT_EQ(r.e[1], 0.5);
  EXPECT_FALSE(r.diverged);
}

TEST(ProcessEnvironment, AsManySamplesAsAskedAreAccepted) {
  ProcessEnvironment env(
      scripted(R"({"type":"response","id":1,"t":[0,1e-3,2e-3,3e-3],"y":[0,0,0,0],"u":[0,0,0,0]})"),
      PidSettings{}, four_samples());
  EXPECT_EQ(env.run({1, 0, 0, 100}).t.size(), 4u);
}

TEST(ProcessEnvironment, PeerMessagesAreCutInErrors) {
  const std::string long_message(5000, 'x');
  ProcessEnvironment env(scripted(R"({"type":"error","id":1,"message":")" + long_message + "\"}"),
                         PidSettings{}, four_samples());
  const std::string message = runtime_error_of([&] { env.run({1, 0, 0, 100}); });
  EXPECT_NE(message.find("reported an error for experiment 1"), std::string::npos) << message;
  // The peer's message and each of the command's three arguments are cut to 80 characters.
  EXPECT_LT(message.size(), 400u) << message;
  EXPECT_NE(message.find("(5000 characters)"), std::string::npos) << message;
}

// --- uslc's last word: bye with the safe gains, on every outcome -------------------------------

namespace {

//! The gains of the bye lines the example peer logged (it appends one per bye it read).
std::vector<PidGains> byes_logged(const fs::path& path) {
  std::vector<PidGains> out;
  std::ifstream in(path);
  for (std::string line; std::getline(in, line);) {
    const json g = json::parse(line).at("gains");
    out.push_back({g.at("kp").get<double>(), g.at("ki").get<double>(), g.at("kd").get<double>(),
                   g.at("n").get<double>()});
  }
  return out;
}

bool same_gains(const PidGains& a, const PidGains& b) {
  return a.kp == b.kp && a.ki == b.ki && a.kd == b.kd && a.n == b.n;
}

}  // namespace

TEST(ProcessEnvironment, ByeLeavesThePlantOnTheSafeGains) {
  REQUIRE_PEER();
  const fs::path dir = scratch("bye");
  ProcessOptions o = peer_options({"--bye-log", (dir / "bye.jsonl").string()});
  PidSettings initial;
  initial.gains = {90, 3, 1, 100};
  {
    ProcessEnvironment env(o, initial, g1_settings());
    EXPECT_TRUE(same_gains(env.safe_gains(), initial.gains));  // at first: the initial gains
    env.run({50, 5, 2, 100});
    env.set_safe_gains({50, 5, 2, 100});
    env.run({500, 5, 2, 100});  // a later experiment that did not become the best
    EXPECT_THROW(env.set_safe_gains({NAN, 1, 1, 100}), std::invalid_argument);
    EXPECT_THROW(env.set_safe_gains({1, 1, 1, 0}), std::invalid_argument);
  }
  const auto byes = byes_logged(dir / "bye.jsonl");
  ASSERT_EQ(byes.size(), 1u);
  EXPECT_TRUE(same_gains(byes[0], {50, 5, 2, 100}));
  fs::remove_all(dir);
}

TEST(ProcessEnvironment, APeerPastTheTimeoutStillHearsTheSafeGains) {
  REQUIRE_PEER();
  const fs::path dir = scratch("slow");
  ProcessOptions o = peer_options({"--slow-after", "1", "--delay", "1.0", "--bye-log", (dir / "bye.jsonl").string()});
  o.timeout = 0.3;
  o.exit_timeout = 4.0;  // time for the slow rig to finish, read bye and exit
  o.log = dir / "transcript.jsonl";
  PidSettings initial;
  initial.gains = {90, 3, 1, 100};
  ProcessEnvironment env(o, initial, g1_settings());
  env.run({90, 3, 1, 100});
  env.set_safe_gains({80, 4, 1.5, 100});
  const std::string message = runtime_error_of([&] { env.run({200, 3, 1, 100}); });
  EXPECT_NE(message.find("did not answer experiment 2 within 0.3 s (timeout)"), std::string::npos) << message;
  const auto byes = byes_logged(dir / "bye.jsonl");
  ASSERT_EQ(byes.size(), 1u);
  EXPECT_TRUE(same_gains(byes[0], {80, 4, 1.5, 100}));
  const std::vector<json> log = read_log(o.log);
  EXPECT_EQ(count_messages(log, "sent", "bye"), 1);
  fs::remove_all(dir);
}

TEST(ProcessEnvironment, AStopRequestEndsTheWaitAndTellsTheSafeGains) {
  REQUIRE_PEER();
  const fs::path dir = scratch("stop");
  ProcessOptions o = peer_options({"--slow-after", "1", "--delay", "0.8", "--bye-log", (dir / "bye.jsonl").string()});
  o.timeout = 30.0;
  o.exit_timeout = 4.0;
  const auto start = std::chrono::steady_clock::now();
  o.stop_requested = [&] { return std::chrono::steady_clock::now() - start > std::chrono::milliseconds(300); };
  ProcessEnvironment env(o, PidSettings{}, g1_settings());
  env.run({90, 3, 1, 100});
  env.set_safe_gains({70, 2, 1, 100});
  const std::string message = runtime_error_of([&] { env.run({200, 3, 1, 100}); });
  EXPECT_NE(message.find("was interrupted while waiting for the answer to experiment 2"), std::string::npos)
      << message;
  const auto byes = byes_logged(dir / "bye.jsonl");
  ASSERT_EQ(byes.size(), 1u);
  EXPECT_TRUE(same_gains(byes[0], {70, 2, 1, 100}));
  EXPECT_FALSE(env.running());
  fs::remove_all(dir);
}
