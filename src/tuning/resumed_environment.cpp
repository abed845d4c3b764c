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

[[noreturn]] void bad_transcript(const std::filesystem::path& file, std::size_t line,
                                 const std::string& problem) {
  throw std::invalid_argument(file.string() + ":" + std::to_string(line) + ": " + problem);
}

//! The request of an experiment entry, or nullptr for another entry.
const json* experiment_sent(const json& entry) {
  const auto sent = entry.find("sent");
  if (sent == entry.end() || !sent->is_object()) return nullptr;
  const auto type = sent->find("type");
  return type != sent->end() && *type == "experiment" ? &*sent : nullptr;
}

//! The reply of an entry received, or nullptr.
const json* received(const json& entry) {
  const auto r = entry.find("received");
  return r != entry.end() && r->is_object() ? &*r : nullptr;
}

//! The request as this run sends it, through JSON text as the transcript holds it (infinite
//! limits become null).
json request_as_recorded(int id, const PidGains& gains, const ExperimentSettings& s,
                         const PidSettings& c) {
  return json::parse(experiment_request(id, gains, s, c).dump());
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
  std::string text;
  for (std::size_t line = 1; std::getline(in, text); ++line) {
    json entry;
    try {
      entry = parse_json_bounded(text);
    } catch (const std::exception& e) {
      bad_transcript(file, line, std::string("not a transcript entry (") + e.what() + ")");
    }
    if (!entry.is_object() || !entry.contains("t"))
      bad_transcript(file, line, "not a transcript entry (no \"t\")");
    if (entry.contains("error") || entry.contains("received_invalid")) break;
    if (const json* sent = experiment_sent(entry)) {
      if (pending) break;  // a request without its reply: the run ended there
      const auto id = sent->find("id");
      if (id == sent->end() || !id->is_number_integer() ||
          id->get<long long>() != static_cast<long long>(record.size()) + 1)
        bad_transcript(file, line, "experiment ids must be 1, 2, 3, ...; this is " +
                                       shown_input(id == sent->end() ? "none" : id->dump()));
      pending = *sent;
    } else if (const json* reply = received(entry); reply && pending) {
      if (reply->value("type", "") != "response") break;  // the peer's error ended the run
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

StepResponse ResumedEnvironment::run(const PidGains& gains) {
  const int id = ++experiments_;
  if (id > recorded()) {
    if (!live_) live_ = make_live_(recorded());
    return live_->run(gains);
  }
  const RecordedExperiment& r = record_[static_cast<std::size_t>(id) - 1];
  if (r.request != request_as_recorded(id, gains, settings_, controller_))
    throw std::invalid_argument(
        "--resume: experiment " + std::to_string(id) + " of this run differs from the record (" +
        shown_input(r.request.dump()) + " was recorded): the case, the seed or uslc changed since");
  ExperimentReply reply = parse_experiment_reply(r.reply, id, settings_);
  if (reply.kind != ExperimentReply::Kind::response)
    throw std::invalid_argument("--resume: the recorded reply to experiment " + std::to_string(id) +
                                " is not a valid response: " + reply.problem);
  return std::move(reply.response);
}

std::string ResumedEnvironment::describe() const {
  if (live_) return live_->describe() + ", resumed after " + std::to_string(recorded()) + " recorded experiments";
  return "a record of " + std::to_string(recorded()) + " experiments";
}

}  // namespace uslc
