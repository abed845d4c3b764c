#include "uslc/tuning/resumed_environment.hpp"

#include <fstream>
#include <optional>
#include <stdexcept>
#include <system_error>

#include "uslc/io/json_bounded.hpp"
#include "uslc/support/shown_input.hpp"
#include "uslc/tuning/process_environment.hpp"

namespace uslc {
namespace {

using nlohmann::json;

constexpr std::uintmax_t kMaxTranscriptBytes = std::uintmax_t{2} << 30;
//! No reply line is longer (ProcessOptions::max_line_bytes' default): a longer one was not a reply.
constexpr std::size_t kMaxLineBytes = std::size_t{256} << 20;

[[noreturn]] void bad_transcript(const std::filesystem::path& file, std::size_t line,
                                 const std::string& problem) {
  throw std::invalid_argument(file.string() + ":" + std::to_string(line) + ": " + problem);
}

//! Whether a message's "type" is `type` (a type that is no string is none).
bool is_type(const json& message, const char* type) {
  const auto it = message.find("type");
  return it != message.end() && *it == type;
}

//! The request of an experiment entry, or nullptr for another entry.
const json* experiment_sent(const json& entry) {
  const auto sent = entry.find("sent");
  return sent != entry.end() && sent->is_object() && is_type(*sent, "experiment") ? &*sent : nullptr;
}

//! The reply of an entry received, or nullptr.
const json* received(const json& entry) {
  const auto r = entry.find("received");
  return r != entry.end() && r->is_object() ? &*r : nullptr;
}

//! The request as this run sends it (with the bounds of protocol 2, if any), through JSON text
//! as the transcript holds it (infinite limits become null).
json request_as_recorded(int id, const PidGains& gains, const ExperimentSettings& s,
                         const PidSettings& c, const SafetyLimits* bounds) {
  json request = experiment_request(id, gains, s, c);
  if (bounds) request["safety"] = abort_bounds(*bounds);
  return json::parse(request.dump());
}

//! The recorded request without what follows from the replies (the peer's fallback gains).
json comparable(json request) {
  if (const auto safety = request.find("safety"); safety != request.end() && safety->is_object())
    safety->erase("safe_gains");
  return request;
}

//! Where a recorded request and this run's part: "its gains are {...} where the record has {...}".
std::string difference(const json& recorded, const json& expected) {
  for (const char* key : {"id", "gains", "settings", "controller", "safety"}) {
    const json a = recorded.contains(key) ? recorded[key] : json(), b = expected.contains(key) ? expected[key] : json();
    if (a != b)
      return std::string("its ") + key + " " + shown_input(b.dump()) + " where the record has " +
             shown_input(a.dump());
  }
  return "the record has " + shown_input(recorded.dump());
}

}  // namespace

std::vector<RecordedExperiment> read_transcript(const std::filesystem::path& file) {
  std::error_code ec;
  const std::uintmax_t size = std::filesystem::file_size(file, ec);
  if (ec) throw std::invalid_argument(file.string() + ": cannot read the transcript: " + ec.message());
  if (size > kMaxTranscriptBytes)
    throw std::invalid_argument(file.string() + ": the transcript is over 2 GiB");
  std::ifstream in(file);
  if (!in) throw std::invalid_argument(file.string() + ": cannot read the transcript");
  std::vector<RecordedExperiment> record;
  std::optional<json> pending;  // the request waiting for its reply
  bool ended = false;           // the session ended: what follows, until a new start, is not the record
  std::string text;
  for (std::size_t line = 1; std::getline(in, text); ++line) {
    if (text.size() > kMaxLineBytes) bad_transcript(file, line, "a line over 256 MiB, which no reply is");
    json entry;
    try {
      entry = parse_json_bounded(text);
    } catch (const std::exception& e) {
      bad_transcript(file, line, std::string("not a transcript entry (") + e.what() + ")");
    }
    if (!entry.is_object() || !entry.contains("t"))
      bad_transcript(file, line, "not a transcript entry (no \"t\")");
    if (entry.contains("started")) ended = false;  // a resumed run's session continues the record
    if (ended) continue;
    const json* sent = experiment_sent(entry);
    const json* reply = received(entry);
    // An error, a request without its reply, or an error reply ends the session's record.
    if (entry.contains("started") || entry.contains("error") || entry.contains("received_invalid") ||
        (sent && pending) || (reply && pending && !is_type(*reply, "response"))) {
      ended = !entry.contains("started");
      pending.reset();
    } else if (sent) {
      const auto id = sent->find("id");
      if (id == sent->end() || !id->is_number_integer() ||
          id->get<long long>() != static_cast<long long>(record.size()) + 1)
        bad_transcript(file, line, "experiment ids must be 1, 2, 3, ...; this is " +
                                       shown_input(id == sent->end() ? "none" : id->dump()));
      pending = *sent;
    } else if (reply && pending) {
      record.push_back({std::move(*pending), reply->dump()});
      pending.reset();
    }
  }
  return record;
}

std::vector<std::string> transcript_lines(const std::vector<RecordedExperiment>& record) {
  std::vector<std::string> lines;
  for (const RecordedExperiment& r : record) {
    lines.push_back("{\"t\":0,\"sent\":" + r.request.dump() + "}");
    lines.push_back("{\"t\":0,\"received\":" + r.reply + "}");
  }
  return lines;
}

ResumedEnvironment::ResumedEnvironment(std::vector<RecordedExperiment> record,
                                       PidSettings controller, ExperimentSettings settings,
                                       LiveFactory make_live)
    : record_(std::move(record)),
      controller_(controller),
      settings_(settings),
      make_live_(std::move(make_live)) {
  controller_.validate();
  settings_.validate();
  if (!make_live_) throw std::invalid_argument("resumed environment: no live environment");
}

StepResponse ResumedEnvironment::run(const PidGains& gains) { return next(gains, std::nullopt); }

StepResponse ResumedEnvironment::run_window(const PidGains& gains, double duration) {
  return next(gains, duration);
}

void ResumedEnvironment::set_abort_limits(const SafetyLimits& limits) {
  abort_ = limits;
  if (live_) live_->set_abort_limits(limits);
}

StepResponse ResumedEnvironment::next(const PidGains& gains, std::optional<double> duration) {
  const int id = ++experiments_;
  if (id > recorded()) {
    if (!live_) {
      live_ = make_live_(recorded());
      if (abort_) live_->set_abort_limits(*abort_);
    }
    return duration ? live_->run_window(gains, *duration) : live_->run(gains);
  }
  const RecordedExperiment& r = record_[static_cast<std::size_t>(id) - 1];
  ExperimentSettings s = settings_;
  if (duration) s.duration = *duration;
  // A protocol 2 peer was sent the bounds in force (and may have stopped at them).
  const SafetyLimits* bounds = r.request.contains("safety") && abort_ ? &*abort_ : nullptr;
  const json recorded_request = comparable(r.request);
  const json expected = request_as_recorded(id, gains, s, controller_, bounds);
  if (recorded_request != expected)
    throw std::invalid_argument("--resume: experiment " + std::to_string(id) +
                                " of this run differs from the record: " +
                                difference(recorded_request, expected) +
                                "; the case or its gains, the seed or uslc changed since the recorded run");
  ExperimentReply reply = parse_experiment_reply(r.reply, id, s, bounds);
  if (reply.kind != ExperimentReply::Kind::response)
    throw std::invalid_argument("--resume: the recorded reply to experiment " + std::to_string(id) +
                                " is not a valid response: " +
                                (reply.problem.empty() ? "not a response" : reply.problem));
  return std::move(reply.response);
}

std::string ResumedEnvironment::describe() const {
  if (live_) return live_->describe() + ", resumed after " + std::to_string(recorded()) + " recorded experiments";
  return "a record of " + std::to_string(recorded()) + " experiments";
}

}  // namespace uslc
