// uslc._core: the compiled half of the Python package uslc (python/uslc/__init__.py is the other).
// Every function releases the GIL while the library works; errors become ValueError
// (std::invalid_argument: bad input) or uslc.Error (the rest), with the library's messages.

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>
#include <pybind11/stl/filesystem.h>

#include <array>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <string>
#include <tuple>
#include <vector>

#include "convert.hpp"
#include "python_environment.hpp"
#include "uslc/experiment/step_experiment.hpp"
#include "uslc/metrics/evaluation.hpp"
#include "uslc/plant/transfer_function.hpp"
#include "uslc/policy/policy.hpp"
#include "uslc/report/json.hpp"
#include "uslc/report/run_summary.hpp"
#include "uslc/report/tuning_report.hpp"
#include "uslc/methods/case_runner.hpp"
#include "uslc/methods/plant_case.hpp"
#include "uslc/support/shown_input.hpp"
#include "uslc/tuning/case_table.hpp"
#include "uslc/tuning/data_files.hpp"

namespace uslc::python {
namespace {

//! One step experiment as `uslc step` runs it.
struct StepRequest {
  std::string plant;
  std::vector<double> pid;  //!< kp, ki, kd[, n]; empty with open_loop
  double duration = 10.0, ts = 0.001, amplitude = 1.0, band = 0.02;
  std::string mode = "continuous";
  bool open_loop = false;
};

struct StepOutput {
  StepResponse response;
  StepEvaluation evaluation;
};

//! The checks and the calls of `uslc step` (apps/uslc/step_command.cpp), with its defaults.
struct PreparedStep {
  Plant plant;
  PidSettings pid;
  ExperimentSettings settings;
  EvaluationOptions evaluation;
};

Plant parse_plant(const std::string& text) {
  try {
    return Plant(parse_transfer_function(text));
  } catch (const std::invalid_argument& e) {
    throw std::invalid_argument("plant \"" + text + "\": " + e.what());
  }
}

PreparedStep prepare_step(const StepRequest& r) {
  PreparedStep p{parse_plant(r.plant), {}, {}, {}};
  if (!r.open_loop) {
    if (r.pid.size() != 3 && r.pid.size() != 4)
      throw std::invalid_argument("pid: expected (kp, ki, kd) or (kp, ki, kd, n), got " +
                                  std::to_string(r.pid.size()) + " values");
    p.pid.gains = {r.pid[0], r.pid[1], r.pid[2], r.pid.size() == 4 ? r.pid[3] : 100.0};
    p.pid.validate();
  }
  if (r.mode != "continuous" && r.mode != "discrete")
    throw std::invalid_argument("mode: expected \"continuous\" or \"discrete\", got \"" + r.mode +
                                "\"");
  ExperimentSettings& s = p.settings;
  s.sample_time = r.ts;
  s.duration = r.duration;
  s.amplitude = r.amplitude;
  s.open_loop = r.open_loop;
  s.mode = r.mode == "discrete" ? ControllerMode::discrete : ControllerMode::continuous;
  s.validate();
  if (!(r.band > 0.0 && r.band < 1.0))
    throw std::invalid_argument("band must be in (0, 1), got " + std::to_string(r.band));
  p.evaluation.step_info.settling_band = r.band;
  p.evaluation.steady_state = known_steady_state(p.plant, p.pid, s);
  return p;
}

StepOutput run_prepared(const PreparedStep& p) {
  StepOutput out;
  out.response = run_step_experiment(p.plant, p.pid, p.settings);
  const StepResponse& x = out.response;
  out.evaluation = evaluate_response(x.sampled(), p.evaluation);
  return out;
}

//! (indicators, t, r, y, u, e): a tuple, the cheapest to build and to unpack.
py::tuple step_experiment(const StepRequest& request) {
  StepOutput out;
  {
    py::gil_scoped_release release;
    out = run_prepared(prepare_step(request));
  }
  nlohmann::json indicators = to_json(out.evaluation);
  indicators["diverged"] = out.response.diverged;
  StepResponse& x = out.response;
  return py::make_tuple(to_python(indicators), to_numpy(std::move(x.t)), to_numpy(std::move(x.r)),
                        to_numpy(std::move(x.y)), to_numpy(std::move(x.u)),
                        to_numpy(std::move(x.e)));
}

//! The C++ call uslc.step makes, timed in C++: `repeats` runs, each time in seconds (the
//! binding's overhead is uslc.step's time over this, bench/python_binding.py).
std::vector<double> time_step_in_cpp(const StepRequest& request, int repeats) {
  py::gil_scoped_release release;
  std::vector<double> seconds;
  for (int i = 0; i < repeats; ++i) {
    const auto start = std::chrono::steady_clock::now();
    const StepOutput out = run_prepared(prepare_step(request));
    nlohmann::json indicators = to_json(out.evaluation);
    indicators["diverged"] = out.response.diverged;
    seconds.push_back(
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
  }
  return seconds;
}

//! The case's tables given as keyword arguments, read by the case reader.
TuningCase case_from_tables(const py::dict& tables, bool require_plant) {
  toml::table root;
  for (const auto& [key, value] : tables) {
    const std::string name = key.cast<std::string>();
    if (value.is_none()) continue;
    if (PyDict_Check(value.ptr())) {
      root.insert_or_assign(
          name, to_toml_table(py::reinterpret_borrow<py::dict>(value), "[" + name + "]"));
    } else {
      py::dict one;
      one[key] = value;
      for (auto&& [k, v] : to_toml_table(one, "")) root.insert_or_assign(k, std::move(v));
    }
  }
  return parse_case(root, "uslc.tune", require_plant);
}

//! The case `uslc tune --plant TF --spec SPEC` derives (methods/plant_case.hpp), read back from
//! its TOML as the CLI does; with its text, what `--print-case` prints, and the probe it came
//! from (for the result's "probe").
std::tuple<TuningCase, std::string, OpenLoopProbe> case_for_transfer_function(
    const std::string& text, const std::string& spec_name, double amplitude) {
  const std::optional<TuningSpec> spec = parse_tuning_spec(spec_name);
  if (!spec)
    throw std::invalid_argument("spec " + shown_input(spec_name) +
                                ": not robust, balanced or fast");
  if (!(std::isfinite(amplitude) && amplitude != 0.0))
    throw std::invalid_argument("amplitude must be finite and non-zero, got " + shown_number(amplitude));
  const TransferFunction tf = parse_transfer_function(text);
  py::gil_scoped_release release;
  const OpenLoopProbe probe = probe_transfer_function(tf, amplitude);
  const std::string toml = case_toml(case_for_plant(text, probe, *spec, amplitude));
  return {parse_case(toml, "uslc.tune"), toml, probe};
}

TuningCase case_from_toml(const std::string& text_or_path, bool is_text) {
  if (is_text) return parse_case(text_or_path, "<text>");
  py::gil_scoped_release release;
  return load_case(find_data_file(text_or_path));
}

struct TuneOptions {
  std::optional<std::string> method;
  std::optional<std::uint64_t> seed;
  std::optional<std::filesystem::path> policy;
  py::object plant_function;  //!< None: simulate the case's [plant]
  py::object on_cycle;        //!< None or f(record dict)
  py::object gains_type;
  std::optional<OpenLoopProbe> probe;  //!< the case was derived from it (case_for_plant)
};

//! What `uslc tune --json` prints (report/run_summary.hpp), and the responses.
py::dict result_dict(TuningResult&& result, const SummaryMargins& margins,
                     const std::optional<OpenLoopProbe>& probe, const CaseLearning& limits) {
  const std::optional<ProbedCase> probed =
      probe ? std::optional<ProbedCase>(ProbedCase{*probe, limits}) : std::nullopt;
  py::dict d = to_python(run_json(result, margins, probed ? &*probed : nullptr));
  py::list responses;
  for (StepResponse& x : result.responses) {
    py::dict r;
    r["t"] = to_numpy(std::move(x.t));
    r["r"] = to_numpy(std::move(x.r));
    r["y"] = to_numpy(std::move(x.y));
    r["u"] = to_numpy(std::move(x.u));
    r["diverged"] = x.diverged;
    responses.append(std::move(r));
  }
  d["responses"] = std::move(responses);
  return d;
}

py::dict tune_case(const TuningCase& tc, const TuneOptions& o) {
  RunCaseOptions ro;
  if (o.method) {
    bool known = false;
    for (auto m : {LearningMethod::uslc, LearningMethod::nelder_mead, LearningMethod::bobyqa,
                   LearningMethod::random, LearningMethod::ziegler_nichols, LearningMethod::simc,
                   LearningMethod::amigo, LearningMethod::mrac})
      if (to_string(m) == *o.method) ro.method = m, known = true;
    if (!known) throw std::invalid_argument("method: unknown method '" + *o.method + "'");
  }
  ro.seed = o.seed;
  if (o.policy) ro.policy_path = find_data_file(*o.policy);
  PythonErrors errors;
  const bool report_cycles = !o.on_cycle.is_none();
  ro.on_cycle = [&](const CycleRecord& c) {
    // Between experiments: Ctrl-C is checked here, and the caller's callback runs.
    errors.call([&] {
      if (report_cycles) o.on_cycle(to_python(cycle_json(c)));
    });
  };
  std::optional<TuningResult> result;
  SummaryMargins margins;
  try {
    if (o.plant_function.is_none()) {
      py::gil_scoped_release release;
      CaseRun run = run_case(tc, ro);
      margins = summary_margins(run);
      result = std::move(run.result);
    } else {
      PythonEnvironment env(o.plant_function, o.gains_type, make_controller(tc),
                            make_experiment(tc), errors);
      py::gil_scoped_release release;
      result = run_case_in(env, tc, ro);
      margins = summary_margins(*result, nullptr);
    }
  } catch (const std::exception&) {
    if (!errors.failed()) throw;
  }
  errors.rethrow();  // the Python exception that ended the tune, if any
  return result_dict(std::move(*result), margins, o.probe, tc.learning);
}

std::string label_space_name(const Policy& p) { return std::string(to_string(p.label_space())); }

//! Policy.predict: one feature vector (17) -> 3 outputs, or a batch (m, 17) -> (m, 3).
py::tuple predict(const Policy& policy,
                  py::array_t<double, py::array::c_style | py::array::forcecast> x, bool limited) {
  if (!(x.ndim() == 1 || x.ndim() == 2) || x.shape(x.ndim() - 1) != kFeatureCount)
    throw std::invalid_argument("predict: expected " + std::to_string(kFeatureCount) +
                                " features (or an array of rows of them)");
  const py::ssize_t rows = x.ndim() == 1 ? 1 : x.shape(0);
  py::array_t<double> out(x.ndim() == 1 ? std::vector<py::ssize_t>{kPolicyOutputCount}
                                        : std::vector<py::ssize_t>{rows, kPolicyOutputCount});
  std::vector<std::string> status(static_cast<std::size_t>(rows));
  {
    // With the GIL held: Policy::predict uses the network's workspace (one thread per Policy),
    // and a query is about a microsecond (docs/POLICY.md).
    const double* in = x.data();
    double* o = out.mutable_data();
    for (py::ssize_t i = 0; i < rows; ++i) {
      std::span<const double, kFeatureCount> f(in + i * kFeatureCount, kFeatureCount);
      std::span<double, kPolicyOutputCount> d(o + i * kPolicyOutputCount, kPolicyOutputCount);
      const PredictStatus s = limited ? policy.predict(f, d) : policy.predict_unlimited(f, d);
      status[static_cast<std::size_t>(i)] = s == PredictStatus::ok        ? "ok"
                                            : s == PredictStatus::limited ? "limited"
                                                                          : "invalid_input";
    }
  }
  if (x.ndim() == 1) return py::make_tuple(out, status[0]);
  return py::make_tuple(out, status);
}

}  // namespace
}  // namespace uslc::python

PYBIND11_MODULE(_core, m) {
  using namespace uslc;
  using namespace uslc::python;
  m.doc() = "uslc: tune a PID loop without a plant model (the compiled part; use the package uslc)";
  // Never destroyed: a Python object must not be released after the interpreter has finalised.
  static auto* const error = new py::exception<std::runtime_error>(m, "Error");
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const std::invalid_argument& e) {
      PyErr_SetString(PyExc_ValueError, e.what());
    } catch (const std::exception& e) {
      (*error)(e.what());
    }
  });

  // One call with plain arguments: a request object built from Python costs another call.
  const auto request = [](std::string plant, std::vector<double> pid, double duration, double ts,
                          std::string mode, double amplitude, double band, bool open_loop) {
    return StepRequest{std::move(plant), std::move(pid), duration,        ts,
                       amplitude,        band,           std::move(mode), open_loop};
  };
  m.def(
      "step",
      [request](std::string plant, std::vector<double> pid, double duration, double ts,
                std::string mode, double amplitude, double band, bool open_loop) {
        return step_experiment(request(std::move(plant), std::move(pid), duration, ts,
                                       std::move(mode), amplitude, band, open_loop));
      },
      "One step experiment: (indicators, t, r, y, u, e), the arrays numpy views");
  m.def(
      "time_step_in_cpp",
      [request](std::string plant, std::vector<double> pid, double duration, double ts,
                std::string mode, double amplitude, double band, bool open_loop, int repeats) {
        return time_step_in_cpp(request(std::move(plant), std::move(pid), duration, ts,
                                        std::move(mode), amplitude, band, open_loop),
                                repeats);
      },
      "The C++ call of step, timed in C++: `repeats` times in seconds (bench/python_binding.py)");

  py::class_<TuningCase>(m, "Case")
      .def_readonly("name", &TuningCase::name)
      .def_readonly("description", &TuningCase::description)
      .def_readonly("source", &TuningCase::source)
      .def_property_readonly("transfer_function",
                             [](const TuningCase& c) { return c.plant.transfer_function; })
      .def_property_readonly("gains",
                             [](const TuningCase& c) {
                               const PidGains& g = c.controller.gains;
                               return py::make_tuple(g.kp, g.ki, g.kd, g.n);
                             })
      .def_property_readonly(
          "method", [](const TuningCase& c) { return std::string(to_string(c.learning.method)); })
      .def_property_readonly("cycles", [](const TuningCase& c) { return c.learning.cycles; })
      .def_property_readonly("duration", [](const TuningCase& c) { return c.experiment.duration; })
      .def_property_readonly("sample_time",
                             [](const TuningCase& c) { return c.experiment.sample_time; })
      .def("__repr__",
           [](const TuningCase& c) { return "<uslc.Case " + c.name + " from " + c.source + ">"; });
  m.def("case_from_toml", &case_from_toml, py::arg("text_or_path"), py::arg("is_text"));
  m.def("case_from_tables", &case_from_tables, py::arg("tables"), py::arg("require_plant"));
  // Opaque: held by a Case from case_for_plant and handed back to tune.
  py::class_<OpenLoopProbe>(m, "_Probe");
  m.def("case_for_transfer_function", &case_for_transfer_function, py::arg("transfer_function"),
        py::arg("spec"), py::arg("amplitude"));

  py::class_<TuneOptions>(m, "_TuneOptions")
      .def(py::init<>())
      .def_readwrite("method", &TuneOptions::method)
      .def_readwrite("seed", &TuneOptions::seed)
      .def_readwrite("policy", &TuneOptions::policy)
      .def_readwrite("plant_function", &TuneOptions::plant_function)
      .def_readwrite("on_cycle", &TuneOptions::on_cycle)
      .def_readwrite("gains_type", &TuneOptions::gains_type)
      .def_readwrite("probe", &TuneOptions::probe);
  m.def("tune", &tune_case, py::arg("case"), py::arg("options"));

  py::class_<Policy>(m, "Policy")
      .def(py::init([](const std::optional<std::filesystem::path>& path) {
             py::gil_scoped_release release;
             return Policy::load(path ? find_data_file(*path) : shipped_policy_path());
           }),
           py::arg("path") = py::none())
      .def("predict", &predict, py::arg("features"), py::arg("limited") = true)
      .def_property_readonly("label_space", &label_space_name)
      .def_property_readonly("feature_names", &Policy::feature_names)
      .def_property_readonly("output_names", &Policy::output_names)
      .def_property_readonly("layer_sizes", &Policy::layer_sizes);
  m.attr("feature_count") = kFeatureCount;
  m.def("shipped_policy_path", [] { return shipped_policy_path(); });
  m.def("data_directories", [] { return data_directories(); });
}
