// An example plant program for uslc's ProcessEnvironment (docs/PROTOCOL.md): it simulates a
// transfer function with run_step_experiment and answers uslc's requests on stdin/stdout in
// JSON lines. Flags make it misbehave, for tests of the error handling.
//
//   uslc_plant_process [--plant TF] [--name NAME] [--crash-after K] [--hang-after K]
//                      [--garbage-after K] [--error-after K] [--lie-after K] [--protocol P]
//                      [--slow-after K --delay S] [--bye-log FILE]
//
// It speaks protocol 2 (--protocol 1: version 1, as a peer written before version 2; another P
// is answered as is, for tests of the refusal): told the safety bounds, it stops an experiment
// where the loop crosses one, as uslc's simulation does (abort_at_bound), and says "aborted".
// TF defaults to G1 = 8/(s^2+0.878*s+21.5). After answering K experiments, the next request
// makes it exit with status 3 (--crash-after), stop answering (--hang-after), answer a line
// that is not JSON (--garbage-after), or answer that one request with an error message and carry on (--error-after).
// --lie-after K answers every later request with the first half of its response, marked
// "aborted" though no bound was crossed (a peer that lies).
// --slow-after K waits S seconds (--delay, default 2) before each answer after the first K, as
// a slow rig does. On bye it says on stderr which gains uslc leaves the plant on; --bye-log
// FILE also appends the bye line there (for tests of uslc's last word).

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <thread>
#include <limits>
#include <stdexcept>
#include <nlohmann/json.hpp>
#include <string>

#include "uslc/experiment/step_experiment.hpp"
#include "uslc/plant/transfer_function.hpp"
#include "uslc/tuning/environment.hpp"

namespace {

using nlohmann::json;

constexpr int kNever = std::numeric_limits<int>::max();

struct Options {
  std::string plant = "8/(s^2+0.878*s+21.5)";
  std::string name = "uslc example plant";
  int crash_after = kNever, hang_after = kNever, garbage_after = kNever, error_after = kNever;
  int slow_after = kNever, lie_after = kNever;
  double delay = 2.0;
  std::string bye_log;
  int protocol = 2;
};

[[noreturn]] void usage(const std::string& problem) {
  std::cerr << "uslc_plant_process: " << problem
            << "\nusage: uslc_plant_process [--plant TF] [--name NAME] [--crash-after K]"
               " [--hang-after K] [--garbage-after K] [--error-after K] [--lie-after K] [--protocol P]"
               " [--slow-after K --delay S] [--bye-log FILE]\n";
  std::exit(2);
}

int count(const std::string& flag, const char* text) {
  char* end = nullptr;
  const long v = std::strtol(text, &end, 10);
  if (*text == '\0' || *end != '\0' || v < 0 || v > 1000000000)
    usage(flag + ": expected a count >= 0, got '" + text + "'");
  return static_cast<int>(v);
}

Options parse(int argc, char** argv) {
  Options o;
  for (int i = 1; i < argc; ++i) {
    const std::string flag = argv[i];
    if (i + 1 >= argc) usage(flag + ": missing value");
    const char* value = argv[++i];
    if (flag == "--plant") o.plant = value;
    else if (flag == "--name") o.name = value;
    else if (flag == "--crash-after") o.crash_after = count(flag, value);
    else if (flag == "--hang-after") o.hang_after = count(flag, value);
    else if (flag == "--garbage-after") o.garbage_after = count(flag, value);
    else if (flag == "--error-after") o.error_after = count(flag, value);
    else if (flag == "--protocol") o.protocol = count(flag, value);
    else if (flag == "--lie-after") o.lie_after = count(flag, value);
    else if (flag == "--slow-after") o.slow_after = count(flag, value);
    else if (flag == "--delay") o.delay = std::atof(value);
    else if (flag == "--bye-log") o.bye_log = value;
    else usage("unknown flag " + flag);
  }
  return o;
}

//! A number of the request; null means the given default (an unbounded limit, "never").
double number(const json& object, const char* key, double if_null) {
  const auto it = object.find(key);
  if (it == object.end() || it->is_null()) return if_null;
  return it->get<double>();
}

void send(const json& message) { std::cout << message.dump() << '\n' << std::flush; }

//! The bounds of a protocol 2 request's "safety" (null: unbounded).
uslc::SafetyLimits bounds_of(const json& safety) {
  const double inf = std::numeric_limits<double>::infinity();
  uslc::SafetyLimits l;
  l.y_min = number(safety, "y_min", -inf);
  l.y_max = number(safety, "y_max", inf);
  l.max_abs_u = number(safety, "max_abs_u", inf);
  l.persistence = safety.value("persistence", 3);
  if (l.persistence < 1) throw std::invalid_argument("safety: persistence must be >= 1");
  return l;
}

//! The response to an experiment request; with protocol 2 bounds it stops where the loop
//! crosses one; `lie` cuts it at half and calls that an abort.
json answer(const uslc::Plant& plant, const json& request, int protocol, bool lie) {
  const double inf = std::numeric_limits<double>::infinity();
  const json& g = request.at("gains");
  const json& s = request.at("settings");
  const json& c = request.at("controller");
  uslc::PidSettings pid;
  pid.gains = {g.at("kp").get<double>(), g.at("ki").get<double>(), g.at("kd").get<double>(),
               g.at("n").get<double>()};
  pid.u_min = number(c, "u_min", -inf);
  pid.u_max = number(c, "u_max", inf);
  pid.setpoint_weight_p = number(c, "setpoint_weight_p", 1.0);
  pid.setpoint_weight_d = number(c, "setpoint_weight_d", 1.0);
  pid.tracking_gain = number(c, "tracking_gain", 0.0);
  const std::string aw = c.value("anti_windup", std::string("clamping"));
  pid.anti_windup = aw == "none"               ? uslc::AntiWindup::none
                    : aw == "back_calculation" ? uslc::AntiWindup::back_calculation
                                               : uslc::AntiWindup::clamping;
  uslc::ExperimentSettings e;
  e.amplitude = number(s, "amplitude", 1.0);
  e.t0 = number(s, "t0", 0.0);
  e.duration = number(s, "duration", 10.0);
  e.sample_time = number(s, "sample_time", 0.01);
  e.mode = s.value("mode", std::string("continuous")) == "discrete"
               ? uslc::ControllerMode::discrete
               : uslc::ControllerMode::continuous;
  e.open_loop = s.value("open_loop", false);
  if (const auto relay = s.find("relay"); relay != s.end() && relay->is_object()) {
    e.relay_amplitude = number(*relay, "amplitude", 0.0);
    e.relay_hysteresis = number(*relay, "hysteresis", 0.0);
  }
  e.noise_std = number(s, "noise_std", 0.0);
  e.noise_seed = s.value("noise_seed", std::uint64_t{0});
  e.disturbance = number(s, "disturbance", 0.0);
  e.disturbance_time = number(s, "disturbance_time", inf);
  e.actuator_min = number(s, "actuator_min", -inf);
  e.actuator_max = number(s, "actuator_max", inf);
  e.divergence_limit = number(s, "divergence_limit", 1e6);
  if (const auto tol = s.find("tolerance"); tol != s.end()) {
    e.tolerance.absolute = number(*tol, "absolute", e.tolerance.absolute);
    e.tolerance.relative = number(*tol, "relative", e.tolerance.relative);
  }
  uslc::StepResponse r = uslc::run_step_experiment(plant, pid, e);
  const auto safety = request.find("safety");
  if (protocol >= 2 && safety != request.end() && safety->is_object()) {
    uslc::abort_at_bound(r, bounds_of(*safety), plant, pid, e);
    if (r.aborted)
      std::cerr << "uslc_plant_process: experiment " << request.at("id").dump()
                << " stopped at a safety bound at t = " << r.t.back() << '\n';
  }
  if (lie) {
    for (auto* v : {&r.t, &r.y, &r.u}) v->resize(std::max<std::size_t>(2, v->size() / 2));
    r.aborted = true;
  }
  // NaN and inf samples go out as null (nlohmann's dump does that for non-finite numbers).
  json reply = {{"type", "response"}, {"id", request.at("id")}, {"t", r.t},
                {"y", r.y},           {"u", r.u},               {"diverged", r.diverged}};
  if (protocol >= 2) reply["aborted"] = r.aborted;
  return reply;
}

}  // namespace

int main(int argc, char** argv) {
  std::ios::sync_with_stdio(false);
  const Options o = parse(argc, argv);
  const uslc::Plant plant(uslc::parse_transfer_function(o.plant));
  std::cerr << "uslc_plant_process: simulating " << plant.describe() << '\n';
  int answered = 0;
  int spoken = 1;  // the version of this session: the hello's
  std::string line;
  while (std::getline(std::cin, line)) {
    if (line.empty()) continue;
    const json request = json::parse(line, nullptr, false);
    if (request.is_discarded() || !request.is_object()) {
      send({{"type", "error"}, {"message", "not a JSON object"}});
      continue;
    }
    const std::string type = request.value("type", std::string());
    if (type == "hello") {
      // Version 2 when uslc offers it ("max_protocol"); a version 1 uslc gets version 1.
      const int offered = request.value("max_protocol", request.value("protocol", 1));
      spoken = o.protocol == 2 && offered < 2 ? 1 : o.protocol;
      json hello = {{"type", "hello"}, {"protocol", spoken}, {"name", o.name}};
      if (spoken >= 2) hello["experiments"] = {"closed_loop", "open_loop", "relay"};
      send(hello);
    } else if (type == "bye") {
      if (const auto g = request.find("gains"); g != request.end()) {
        std::cerr << "uslc_plant_process: bye: leaving the plant on " << g->dump() << '\n';
        if (!o.bye_log.empty()) std::ofstream(o.bye_log, std::ios::app) << line << '\n';
      }
      return 0;
    } else if (type == "experiment") {
      if (answered >= o.crash_after) std::_Exit(3);
      if (answered >= o.slow_after) std::this_thread::sleep_for(std::chrono::duration<double>(o.delay));
      if (answered >= o.hang_after) {
        for (;;) pause();
      }
      if (answered >= o.garbage_after) {
        std::cout << "this is not JSON {{{ but a plant that lost its mind" << std::endl;
        ++answered;
        continue;
      }
      if (answered == o.error_after) {
        send({{"type", "error"}, {"id", request.value("id", 0)}, {"message", "sensor offline"}});
        ++answered;
        continue;
      }
      try {
        send(answer(plant, request, spoken, answered >= o.lie_after));
      } catch (const std::exception& ex) {
        send({{"type", "error"}, {"id", request.value("id", 0)}, {"message", ex.what()}});
      }
      ++answered;
    } else {
      send({{"type", "error"}, {"message", "unknown message type '" + type + "'"}});
    }
  }
  return 0;  // stdin closed: uslc is gone
}
