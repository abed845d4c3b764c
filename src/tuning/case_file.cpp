#include "uslc/tuning/case_file.hpp"

#include <toml++/toml.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <initializer_list>
#include <set>
#include <span>
#include <sstream>
#include <stdexcept>
#include <type_traits>

#include "uslc/plant/nonlinear_plant.hpp"
#include "uslc/plant/transfer_function.hpp"
#include "uslc/plant/uncertainty.hpp"
#include "uslc/support/shown_input.hpp"
#include "uslc/tuning/case_table.hpp"

namespace uslc {
namespace {

std::string_view type_name(const toml::node& node) {
  switch (node.type()) {
    case toml::node_type::table: return "table";
    case toml::node_type::array: return "array";
    case toml::node_type::string: return "string";
    case toml::node_type::integer: return "integer";
    case toml::node_type::floating_point: return "float";
    case toml::node_type::boolean: return "boolean";
    case toml::node_type::date: return "date";
    case toml::node_type::time: return "time";
    case toml::node_type::date_time: return "date-time";
    default: return "nothing";
  }
}

std::string line_of(const toml::node* node) {
  if (node == nullptr || node->source().begin.line == 0) return "";
  return " (line " + std::to_string(node->source().begin.line) + ")";
}

//! One TOML table being read: every key taken is marked, finish() rejects the others.
class Section {
 public:
  //! path: "[controller]", "[plant.nonlinear]", "[morphing] schedule[2]", or "" (top level).
  Section(const toml::table& table, std::string path, std::string source)
      : table_(table), path_(std::move(path)), source_(std::move(source)) {}

  [[noreturn]] void fail(std::string_view key, const std::string& problem,
                         const toml::node* where = nullptr) const {
    std::string text = source_ + ": ";
    if (!path_.empty()) text += path_ + " ";
    if (where == nullptr) where = table_.get(key);
    text += std::string(key) + ": " + problem + line_of(where ? where : &table_);
    throw std::invalid_argument(text);
  }
  [[noreturn]] void fail_here(const std::string& problem) const {
    std::string text = source_ + ": ";
    text += (path_.empty() ? std::string("case") : path_) + ": " + problem + line_of(&table_);
    throw std::invalid_argument(text);
  }

  const toml::node* find(std::string_view key) {
    const toml::node* node = table_.get(key);
    if (node != nullptr) used_.insert(std::string(key));
    return node;
  }
  bool has(std::string_view key) const { return table_.get(key) != nullptr; }

  std::optional<double> number(std::string_view key) {
    const toml::node* node = find(key);
    if (node == nullptr) return std::nullopt;
    if (const auto* i = node->as_integer()) return static_cast<double>(i->get());
    if (const auto* f = node->as_floating_point()) {
      if (std::isnan(f->get())) fail(key, "expected a number, got nan", node);
      return f->get();
    }
    fail(key, "expected a number, got " + std::string(type_name(*node)), node);
  }
  double number(std::string_view key, double fallback) { return number(key).value_or(fallback); }
  double required_number(std::string_view key) {
    const auto v = number(key);
    if (!v) fail(key, "missing (a number is required)");
    return *v;
  }
  std::optional<std::int64_t> integer(std::string_view key) {
    const toml::node* node = find(key);
    if (node == nullptr) return std::nullopt;
    if (const auto* i = node->as_integer()) return i->get();
    fail(key, "expected an integer, got " + std::string(type_name(*node)), node);
  }
  std::optional<bool> boolean(std::string_view key) {
    const toml::node* node = find(key);
    if (node == nullptr) return std::nullopt;
    if (const auto* b = node->as_boolean()) return b->get();
    fail(key, "expected true or false, got " + std::string(type_name(*node)), node);
  }
  std::optional<std::string> string(std::string_view key) {
    const toml::node* node = find(key);
    if (node == nullptr) return std::nullopt;
    if (const auto* s = node->as_string()) return s->get();
    fail(key, "expected a string, got " + std::string(type_name(*node)), node);
  }
  const toml::table* table(std::string_view key) {
    const toml::node* node = find(key);
    if (node == nullptr) return nullptr;
    if (const auto* t = node->as_table()) return t;
    fail(key, "expected a table, got " + std::string(type_name(*node)), node);
  }
  const toml::array* array(std::string_view key) {
    const toml::node* node = find(key);
    if (node == nullptr) return nullptr;
    if (const auto* a = node->as_array()) return a;
    fail(key, "expected an array, got " + std::string(type_name(*node)), node);
  }
  //! One of the names, or fallback if absent.
  template <typename Enum>
  Enum choice(std::string_view key, std::initializer_list<std::pair<std::string_view, Enum>> names,
              Enum fallback) {
    return choice_in(key, std::span(names.begin(), names.size()), fallback);
  }
  //! The same with a table of names (case_file.hpp's).
  template <typename Enum>
  Enum choice_in(std::string_view key,
                 std::span<const std::pair<std::string_view, std::type_identity_t<Enum>>> names,
                 Enum fallback) {
    const auto text = string(key);
    if (!text) return fallback;
    std::string list;
    for (const auto& [name, value] : names) {
      if (*text == name) return value;
      list += (list.empty() ? "\"" : ", \"") + std::string(name) + "\"";
    }
    fail(key, "expected one of " + list + ", got \"" + shown_input(*text) + "\"", table_.get(key));
  }

  //! Value checks, named after the key.
  double positive(std::string_view key, double v) const {
    if (!(std::isfinite(v) && v > 0.0)) fail(key, "must be finite and > 0, got " + shown_number(v), table_.get(key));
    return v;
  }
  double non_negative(std::string_view key, double v) const {
    if (!(std::isfinite(v) && v >= 0.0))
      fail(key, "must be finite and >= 0, got " + shown_number(v), table_.get(key));
    return v;
  }
  double finite(std::string_view key, double v) const {
    if (!std::isfinite(v)) fail(key, "must be finite, got " + shown_number(v), table_.get(key));
    return v;
  }
  std::uint64_t seed(std::string_view key, std::uint64_t fallback) {
    const auto v = integer(key);
    if (!v) return fallback;
    if (*v < 0) fail(key, "must be >= 0, got " + std::to_string(*v), table_.get(key));
    return static_cast<std::uint64_t>(*v);
  }

  //! Rejects every key not taken.
  void finish() const {
    for (const auto& [key, node] : table_) {
      if (used_.count(std::string(key.str())) != 0) continue;
      std::string text = source_ + ": unknown key ";
      if (!path_.empty()) text += path_ + " ";
      text += std::string(key.str()) + line_of(&node);
      throw std::invalid_argument(text);
    }
  }

  const std::string& path() const { return path_; }
  const std::string& source() const { return source_; }

 private:
  const toml::table& table_;
  std::string path_;
  std::string source_;
  std::set<std::string> used_;
};

//! Reads the plant keys of [plant] or of a morphing entry (transfer_function | nonlinear,
//! uncertainty, seed); `defaults` gives the uncertainty and seed when absent.
CasePlant read_plant(Section& s, const CasePlant& defaults) {
  CasePlant p;
  p.transfer_function = s.string("transfer_function");
  if (const toml::table* nl = s.table("nonlinear")) {
    const std::string path = s.path().empty() ? "[nonlinear]"
                             : s.path().front() == '[' && s.path().back() == ']'
                                 ? s.path().substr(0, s.path().size() - 1) + ".nonlinear]"
                                 : s.path() + " nonlinear";
    Section n(*nl, path, s.source());
    CaseNonlinear c;
    const auto f = n.string("f");
    if (!f) n.fail("f", "missing (the expression f(x1, x2, t) is required)");
    c.f = *f;
    c.w = n.positive("w", n.number("w", 1.0));
    if (const toml::array* x0 = n.array("x0")) {
      if (x0->size() != 2)
        n.fail("x0", "expected 2 numbers [x1, x2], got " + std::to_string(x0->size()), x0);
      for (std::size_t i = 0; i < 2; ++i) {
        const toml::node& v = *x0->get(i);
        if (const auto* a = v.as_integer()) c.x0[i] = static_cast<double>(a->get());
        else if (const auto* b = v.as_floating_point()) c.x0[i] = b->get();
        else n.fail("x0", "expected numbers, got " + std::string(type_name(v)), &v);
        if (!std::isfinite(c.x0[i])) n.fail("x0", "must be finite", &v);
      }
    }
    n.finish();
    try {
      make_expression_plant(c.f, c.w, c.x0[0], c.x0[1]);
    } catch (const std::invalid_argument& e) {
      n.fail("f", e.what());
    }
    p.nonlinear = c;
  }
  if (p.transfer_function && p.nonlinear)
    s.fail_here("give either transfer_function or nonlinear, not both");
  if (!p.transfer_function && !p.nonlinear)
    s.fail_here("missing the plant: transfer_function = \"...\" or nonlinear = {f = \"...\"}");
  if (p.transfer_function) {
    std::optional<TransferFunction> tf;
    try {
      tf = parse_transfer_function(*p.transfer_function);
    } catch (const std::invalid_argument& e) {  // ParseError names the position
      s.fail("transfer_function", "\"" + shown_input(*p.transfer_function) + "\": " + e.what());
    }
    if (tf->num.size() == 1 && tf->num[0] == 0.0)
      s.fail("transfer_function",
             "\"" + shown_input(*p.transfer_function) +
                 "\" is zero: the plant's output would never depend on its input");
    if (!tf->strictly_proper())
      s.fail("transfer_function", "must be strictly proper for a closed loop, got \"" +
                                      shown_input(*p.transfer_function) + "\"");
  }
  p.uncertainty = s.number("uncertainty", defaults.uncertainty);
  if (!(p.uncertainty >= 0.0 && p.uncertainty < 1.0))
    s.fail("uncertainty", "must be in [0, 1), got " + shown_number(p.uncertainty));
  p.seed = s.seed("seed", defaults.seed);
  return p;
}

CaseController read_controller(Section& s, double& ts) {
  CaseController c;
  c.gains.kp = s.finite("kp", s.required_number("kp"));
  c.gains.ki = s.finite("ki", s.required_number("ki"));
  c.gains.kd = s.finite("kd", s.required_number("kd"));
  c.gains.n = s.positive("n", s.number("n", 100.0));
  c.mode = s.choice("mode",
                    {{"continuous", ControllerMode::continuous},
                     {"discrete", ControllerMode::discrete}},
                    ControllerMode::continuous);
  if (const auto v = s.number("ts")) {
    if (c.mode != ControllerMode::discrete)
      s.fail("ts", "only for mode = \"discrete\" (a continuous PID has no sample time)");
    ts = s.positive("ts", *v);
  }
  c.u_min = s.number("u_min", c.u_min);
  c.u_max = s.number("u_max", c.u_max);
  if (c.u_min == std::numeric_limits<double>::infinity()) s.fail("u_min", "must not be +inf");
  if (c.u_max == -std::numeric_limits<double>::infinity()) s.fail("u_max", "must not be -inf");
  if (!(c.u_min < c.u_max))
    s.fail("u_max", "must be > u_min, got u_min = " + shown_number(c.u_min) + ", u_max = " + shown_number(c.u_max));
  c.anti_windup = s.choice("anti_windup",
                           {{"none", AntiWindup::none},
                            {"clamping", AntiWindup::clamping},
                            {"back-calculation", AntiWindup::back_calculation}},
                           AntiWindup::clamping);
  c.setpoint_weight_p = s.finite("setpoint_weight_p", s.number("setpoint_weight_p", 1.0));
  c.setpoint_weight_d = s.finite("setpoint_weight_d", s.number("setpoint_weight_d", 1.0));
  if (const toml::array* fixed = s.array("fixed")) {
    const std::pair<const char*, double> gains[3] = {
        {"kp", c.gains.kp}, {"ki", c.gains.ki}, {"kd", c.gains.kd}};
    for (const toml::node& entry : *fixed) {
      const auto* name = entry.as_string();
      std::size_t i = 0;
      while (name != nullptr && i < 3 && name->get() != gains[i].first) ++i;
      if (name == nullptr || i == 3)
        s.fail("fixed", "expected names among \"kp\", \"ki\", \"kd\"", &entry);
      if (c.fixed[i]) s.fail("fixed", "names " + std::string(gains[i].first) + " twice", &entry);
      if (gains[i].second != 0.0) {
        s.fail("fixed",
               std::string("only a gain of 0 can be fixed, got ") + gains[i].first + " = " +
                   shown_number(gains[i].second),
               &entry);
      }
      c.fixed[i] = true;
    }
  }
  s.finish();
  return c;
}

CaseExperiment read_experiment(Section& s, double controller_ts) {
  CaseExperiment e;
  e.amplitude = s.finite("amplitude", s.number("amplitude", 1.0));
  if (e.amplitude == 0.0) s.fail("amplitude", "must not be 0 (no step)");
  e.duration = s.positive("duration", s.required_number("duration"));
  if (const auto ts = s.number("sample_time")) {
    e.sample_time = s.positive("sample_time", *ts);
    if (controller_ts > 0.0 &&
        std::abs(controller_ts - e.sample_time) > 1e-12 * std::max(controller_ts, e.sample_time)) {
      s.fail("sample_time", "must equal [controller] ts (the experiment samples at the "
                            "controller's rate), got " + shown_number(e.sample_time) + " and " +
                                shown_number(controller_ts));
    }
  } else if (controller_ts > 0.0) {
    e.sample_time = controller_ts;
  } else {
    s.fail("sample_time", "missing (a number is required)");
  }
  if (e.duration < e.sample_time)
    s.fail("duration", "must be at least one sample time, got " + shown_number(e.duration));
  e.t0 = s.non_negative("t0", s.number("t0", 0.0));
  if (!(e.t0 < e.duration)) s.fail("t0", "must be < duration, got " + shown_number(e.t0));
  e.noise_std = s.non_negative("noise_std", s.number("noise_std", 0.0));
  e.noise_seed = s.seed("noise_seed", 0);
  e.noise_time = s.non_negative("noise_time", s.number("noise_time", 0.0));
  e.drift = s.finite("drift", s.number("drift", 0.0));
  e.quantum = s.non_negative("quantum", s.number("quantum", 0.0));
  e.disturbance = s.finite("disturbance", s.number("disturbance", 0.0));
  e.disturbance_time = s.number("disturbance_time", e.disturbance_time);
  if (!(e.disturbance_time >= 0.0))
    s.fail("disturbance_time", "must be >= 0, got " + shown_number(e.disturbance_time));
  e.actuator_min = s.number("actuator_min", e.actuator_min);
  e.actuator_max = s.number("actuator_max", e.actuator_max);
  if (!(e.actuator_min < e.actuator_max))
    s.fail("actuator_max", "must be > actuator_min, got " + shown_number(e.actuator_max));
  e.divergence_limit = s.positive("divergence_limit", s.number("divergence_limit", 1e6));
  s.finish();
  return e;
}

void read_target(Section& s, CaseTarget& t) {
  t.indicators = s.choice("indicators",
                          {{"paper", IndicatorSet::paper}, {"standard", IndicatorSet::standard}},
                          IndicatorSet::paper);
  const bool standard = t.indicators == IndicatorSet::standard;
  auto value = [&](std::string_view key, double fallback) {
    const auto v = s.number(key);
    if (!v && standard)
      s.fail(key, "missing (required with indicators = \"standard\": the defaults are the "
                  "paper's)");
    return v.value_or(fallback);
  };
  t.values.overshoot = s.non_negative("overshoot", value("overshoot", t.values.overshoot));
  t.values.error = s.non_negative("error", value("error", t.values.error));
  t.values.rise_time = s.positive("rise_time", value("rise_time", t.values.rise_time));
  t.values.settling_time =
      s.positive("settling_time", value("settling_time", t.values.settling_time));
  t.scale = s.choice("scale",
                     {{"absolute", CostScale::absolute}, {"relative", CostScale::relative}},
                     CostScale::absolute);
  if (s.has("settling_band") && !standard)
    s.fail("settling_band", "only for indicators = \"standard\"");
  t.settling_band = s.number("settling_band", t.settling_band);
  if (!(t.settling_band > 0.0 && t.settling_band < 1.0))
    s.fail("settling_band", "must be in (0, 1), got " + shown_number(t.settling_band));
  s.finish();
}

void read_weights(Section& s, CostWeights& w) {
  w.a = s.non_negative("a", s.number("a", w.a));
  w.b = s.non_negative("b", s.number("b", w.b));
  w.c = s.non_negative("c", s.number("c", w.c));
  w.d = s.non_negative("d", s.number("d", w.d));
  if (w.a + w.b + w.c + w.d == 0.0) s.fail_here("the weights must not all be 0");
  s.finish();
}

CaseLearning read_learning(Section& s) {
  CaseLearning l;
  l.method = s.choice_in("method", kLearningMethodNames, LearningMethod::uslc);
  if (const auto cycles = s.integer("cycles")) {
    if (*cycles < 1 || *cycles > 1000000)
      s.fail("cycles", "must be in [1, 1000000], got " + std::to_string(*cycles));
    l.cycles = static_cast<int>(*cycles);
  }
  l.alpha = s.positive("alpha", s.number("alpha", l.alpha));
  l.threshold = s.non_negative("threshold", s.number("threshold", l.threshold));
  l.stop_at_target = s.boolean("stop_at_target").value_or(l.stop_at_target);
  l.max_sensitivity = s.number("max_sensitivity", l.max_sensitivity);
  if (!(l.max_sensitivity == 0.0 || (std::isfinite(l.max_sensitivity) && l.max_sensitivity > 1.0)))
    s.fail("max_sensitivity", "must be 0 (no robustness check) or > 1, got " +
                                  std::to_string(l.max_sensitivity));
  if (s.has("overshoot_limit")) {
    l.overshoot_limit = s.number("overshoot_limit", 0.0);
    if (!(std::isfinite(l.overshoot_limit) && l.overshoot_limit >= 0.0))
      s.fail("overshoot_limit", "must be finite and >= 0 (a fraction of the step), got " + shown_number(l.overshoot_limit));
  }
  if (const auto n = s.integer("settle_experiments")) {
    if (*n < 0 || *n > 1000000) s.fail("settle_experiments", "must be in [0, 1000000], got " + std::to_string(*n));
    l.settle_experiments = static_cast<int>(*n);
  }
  l.settle_tolerance = s.non_negative("settle_tolerance", s.number("settle_tolerance", l.settle_tolerance));
  l.verify = s.boolean("verify").value_or(l.verify);
  l.verify_max_window = s.number("verify_max_window", l.verify_max_window);
  if (!(std::isfinite(l.verify_max_window) && l.verify_max_window >= 1.0 && l.verify_max_window <= 1000.0))
    s.fail("verify_max_window", "must be in [1, 1000] (times the window), got " + shown_number(l.verify_max_window));
  l.second_start = s.non_negative("second_start", s.number("second_start", l.second_start));
  l.second_start_pi = s.number("second_start_pi", l.second_start_pi);
  if (!(std::isfinite(l.second_start_pi) && l.second_start_pi > 0.0))
    s.fail("second_start_pi", "must be finite and > 0, got " + std::to_string(l.second_start_pi));
  if (const auto descents = s.integer("descents")) {
    if (*descents < 1 || *descents > 1000) s.fail("descents", "must be in [1, 1000], got " + std::to_string(*descents));
    l.descents = static_cast<int>(*descents);
  }
  if (const auto proposals = s.integer("model_proposals")) {
    if (*proposals < 0 || *proposals > 1000)
      s.fail("model_proposals", "must be in [0, 1000], got " + std::to_string(*proposals));
    l.model_proposals = static_cast<int>(*proposals);
  }
  l.refinement = s.choice_in("refinement", kRefinementNames, l.refinement);
  if (const auto policy = s.string("policy")) {
    if (policy->empty()) s.fail("policy", "must not be empty");
    l.policy = *policy;
  }
  s.finish();
  return l;
}

//! [safety]: the constraints, and the Ms limit (into the learning's, where it was first).
void read_safety(Section& s, SafetyConstraints& c, SafetyFilterSettings& f, double& max_sensitivity,
                 bool sensitivity_set) {
  if (s.has("max_sensitivity") && sensitivity_set)
    s.fail("max_sensitivity", "given in [learning] too: keep one");
  max_sensitivity = s.number("max_sensitivity", max_sensitivity);
  if (!(max_sensitivity == 0.0 || (std::isfinite(max_sensitivity) && max_sensitivity > 1.0)))
    s.fail("max_sensitivity", "must be 0 (no robustness check) or > 1, got " + shown_number(max_sensitivity));
  c.max_overshoot = s.non_negative("max_overshoot", s.number("max_overshoot", c.max_overshoot));
  c.y_min = s.number("y_min", c.y_min);
  c.y_max = s.number("y_max", c.y_max);
  if (!(c.y_min < c.y_max)) s.fail("y_max", "must be above y_min");
  c.max_abs_u = s.non_negative("max_abs_u", s.number("max_abs_u", c.max_abs_u));
  if (!std::isfinite(c.max_abs_u)) s.fail("max_abs_u", "must be finite (0: the default)");
  if (const auto n = s.integer("persistence")) {
    if (*n < 1 || *n > 1000) s.fail("persistence", "must be in [1, 1000], got " + std::to_string(*n));
    c.persistence = static_cast<int>(*n);
  }
  f.enabled = s.boolean("filter").value_or(f.enabled);
  f.confidence = s.number("filter_confidence", f.confidence);
  if (!(f.confidence > 0.0 && f.confidence < 1.0))
    s.fail("filter_confidence", "must be in (0, 1), got " + shown_number(f.confidence));
  f.margin = s.number("filter_margin", f.margin);
  if (!(f.margin >= 0.0 && f.margin < 1.0))
    s.fail("filter_margin", "must be in [0, 1), got " + shown_number(f.margin));
  s.finish();
}

std::vector<MorphingStep> read_morphing(Section& s, const CasePlant& base) {
  std::vector<MorphingStep> steps;
  const toml::array* schedule = s.array("schedule");
  if (schedule == nullptr) s.fail("schedule", "missing (an array of {at_experiment, plant})");
  for (std::size_t i = 0; i < schedule->size(); ++i) {
    const toml::node& node = *schedule->get(i);
    const std::string path = s.path() + " schedule[" + std::to_string(i) + "]";
    const toml::table* entry = node.as_table();
    if (entry == nullptr) {
      s.fail("schedule[" + std::to_string(i) + "]",
             "expected a table, got " + std::string(type_name(node)), &node);
    }
    Section e(*entry, path, s.source());
    MorphingStep step;
    const auto at = e.integer("at_experiment");
    if (!at) e.fail("at_experiment", "missing (an integer is required)");
    if (*at < 1 || *at > 1000000000)
      e.fail("at_experiment", "must be >= 1, got " + std::to_string(*at));
    step.at_experiment = static_cast<int>(*at);
    if (!steps.empty() && step.at_experiment <= steps.back().at_experiment) {
      e.fail("at_experiment", "must increase along the schedule, got " +
                                  std::to_string(step.at_experiment) + " after " +
                                  std::to_string(steps.back().at_experiment));
    }
    step.plant = read_plant(e, base);
    e.finish();
    steps.push_back(std::move(step));
  }
  s.finish();
  return steps;
}

}  // namespace

TuningCase parse_case(std::string_view toml_text, std::string_view source_name) {
  const std::string source(source_name);
  toml::table root;
  try {
    root = toml::parse(toml_text, source_name);
  } catch (const toml::parse_error& e) {
    throw std::invalid_argument(source + ":" + std::to_string(e.source().begin.line) + ":" +
                                std::to_string(e.source().begin.column) +
                                ": TOML syntax error: " + std::string(e.description()));
  }
  return parse_case(root, source_name);
}

TuningCase parse_case(const toml::table& root, std::string_view source_name, bool require_plant) {
  const std::string source(source_name);
  Section top(root, "", source);
  TuningCase c;
  c.source = source;
  c.name = top.string("name").value_or(std::filesystem::path(source).stem().string());
  c.description = top.string("description").value_or("");

  const toml::table* plant = top.table("plant");
  if (plant == nullptr && require_plant)
    top.fail("[plant]", "missing (the plant table is required)");
  if (plant != nullptr) {
    Section s(*plant, "[plant]", source);
    c.plant = read_plant(s, CasePlant{});
    s.finish();
  }
  double controller_ts = 0.0;
  const toml::table* controller = top.table("controller");
  if (controller == nullptr)
    top.fail("[controller]", "missing (the initial gains kp, ki, kd are required)");
  {
    Section s(*controller, "[controller]", source);
    c.controller = read_controller(s, controller_ts);
  }
  const toml::table* experiment = top.table("experiment");
  if (experiment == nullptr)
    top.fail("[experiment]", "missing (duration and sample_time are required)");
  {
    Section s(*experiment, "[experiment]", source);
    c.experiment = read_experiment(s, controller_ts);
  }
  if (const toml::table* t = top.table("target")) {
    Section s(*t, "[target]", source);
    read_target(s, c.target);
  }
  if (const toml::table* w = top.table("weights")) {
    Section s(*w, "[weights]", source);
    read_weights(s, c.target.weights);
  }
  if (const toml::table* l = top.table("learning")) {
    Section s(*l, "[learning]", source);
    c.learning = read_learning(s);
  }
  if (const toml::table* t = top.table("safety")) {
    Section s(*t, "[safety]", source);
    const toml::table* l = top.table("learning");
    read_safety(s, c.safety, c.filter, c.learning.max_sensitivity, l && l->get("max_sensitivity"));
  }
  if (const toml::table* m = top.table("morphing")) {
    Section s(*m, "[morphing]", source);
    c.morphing = read_morphing(s, c.plant);
  }
  top.finish();

  // The library's own checks of the combination (they should not fire after the checks above).
  try {
    make_controller(c).validate();
    make_experiment(c).validate();
    make_cost_options(c).validate();
  } catch (const std::invalid_argument& e) {
    throw std::invalid_argument(source + ": " + e.what());
  }
  return c;
}

TuningCase load_case(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::invalid_argument(path.string() + ": cannot read the case file");
  std::ostringstream text;
  text << in.rdbuf();
  if (in.bad()) throw std::invalid_argument(path.string() + ": cannot read the case file");
  return parse_case(text.str(), path.string());
}

Plant make_plant(const CasePlant& p) {
  if (p.transfer_function) {
    const TransferFunction tf = parse_transfer_function(*p.transfer_function);
    if (p.uncertainty == 0.0) return Plant(tf);
    return Plant(apply_relative_bias(tf, p.uncertainty, p.seed));
  }
  if (p.nonlinear) {
    const CaseNonlinear& n = *p.nonlinear;
    const double w = apply_relative_bias(std::vector<double>{n.w}, p.uncertainty, p.seed)[0];
    return Plant(std::shared_ptr<const ContinuousPlant>(
        make_expression_plant(n.f, w, n.x0[0], n.x0[1])));
  }
  throw std::invalid_argument("case plant: neither transfer_function nor nonlinear is set");
}

Plant make_plant(const TuningCase& tuning_case) { return make_plant(tuning_case.plant); }

PidSettings make_controller(const TuningCase& tuning_case) {
  const CaseController& c = tuning_case.controller;
  PidSettings pid;
  pid.gains = c.gains;
  pid.u_min = c.u_min;
  pid.u_max = c.u_max;
  pid.anti_windup = c.anti_windup;
  pid.setpoint_weight_p = c.setpoint_weight_p;
  pid.setpoint_weight_d = c.setpoint_weight_d;
  return pid;
}

ExperimentSettings make_experiment(const TuningCase& tuning_case) {
  const CaseExperiment& e = tuning_case.experiment;
  ExperimentSettings s;
  s.amplitude = e.amplitude;
  s.t0 = e.t0;
  s.duration = e.duration;
  s.sample_time = e.sample_time;
  s.mode = tuning_case.controller.mode;
  s.noise_std = e.noise_std;
  s.noise_seed = e.noise_seed;
  s.noise_time = e.noise_time;
  s.drift = e.drift;
  s.quantum = e.quantum;
  s.disturbance = e.disturbance;
  s.disturbance_time = e.disturbance_time;
  s.actuator_min = e.actuator_min;
  s.actuator_max = e.actuator_max;
  s.divergence_limit = e.divergence_limit;
  return s;
}

std::vector<std::pair<int, Plant>> make_morphing_schedule(const TuningCase& tuning_case) {
  std::vector<std::pair<int, Plant>> schedule;
  schedule.reserve(tuning_case.morphing.size());
  for (const MorphingStep& step : tuning_case.morphing)
    schedule.emplace_back(step.at_experiment, make_plant(step.plant));
  return schedule;
}

CostOptions make_cost_options(const TuningCase& tuning_case) {
  CostOptions o;
  o.target = tuning_case.target.values;
  o.weights = tuning_case.target.weights;
  o.scale = tuning_case.target.scale;
  o.window = tuning_case.experiment.duration - tuning_case.experiment.t0;
  o.amplitude = tuning_case.experiment.amplitude;
  return o;
}

namespace {

//! The name of value in table (every enumerator is in its table).
template <typename Enum, std::size_t N>
std::string_view name_in(const std::array<std::pair<std::string_view, Enum>, N>& table,
                         Enum value) {
  for (const auto& [name, v] : table)
    if (v == value) return name;
  return "?";
}

template <typename Enum, std::size_t N>
std::optional<Enum> value_in(const std::array<std::pair<std::string_view, Enum>, N>& table,
                             std::string_view name) {
  for (const auto& [n, v] : table)
    if (n == name) return v;
  return std::nullopt;
}

}  // namespace

std::string_view to_string(LearningMethod method) {
  return name_in(kLearningMethodNames, method);
}
std::string_view to_string(CaseRefinement refinement) {
  return name_in(kRefinementNames, refinement);
}

std::optional<LearningMethod> learning_method_named(std::string_view name) {
  return value_in(kLearningMethodNames, name);
}
std::optional<CaseRefinement> refinement_named(std::string_view name) {
  return value_in(kRefinementNames, name);
}

std::string_view to_string(IndicatorSet indicators) {
  return indicators == IndicatorSet::standard ? "standard" : "paper";
}

}  // namespace uslc
