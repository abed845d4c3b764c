#include "python_environment.hpp"

#include <cmath>

#include "convert.hpp"
#include "uslc/tuning/process_environment.hpp"

namespace uslc::python {

PythonEnvironment::PythonEnvironment(py::object function, py::object gains_type,
                                     PidSettings controller, ExperimentSettings settings,
                                     PythonErrors& errors)
    : function_(std::move(function)),
      gains_type_(std::move(gains_type)),
      controller_(controller),
      settings_(settings),
      errors_(errors) {
  controller_.validate();
  settings_.validate();
  name_ = py::hasattr(function_, "__qualname__") ? py::str(function_.attr("__qualname__"))
                                                 : py::str(py::repr(function_));
}

PythonEnvironment::~PythonEnvironment() {
  // The Python references may only be dropped with the GIL held.
  py::gil_scoped_acquire gil;
  function_ = py::object();
  gains_type_ = py::object();
}

StepResponse PythonEnvironment::run(const PidGains& gains) {
  const int id = ++experiments_;
  const std::string what =
      "uslc.tune: plant function " + name_ + ", experiment " + std::to_string(id);
  const nlohmann::json request = experiment_request(id, gains, settings_, controller_);
  StepResponse out;
  const bool bad_shape = errors_.call([&] {
    py::dict experiment = to_python(request["settings"], false);
    experiment["id"] = id;
    experiment["controller"] = to_python(request["controller"], false);
    const py::object reply =
        function_(gains_type_(gains.kp, gains.ki, gains.kd, gains.n), experiment);
    if (!py::isinstance<py::tuple>(reply) && !py::isinstance<py::list>(reply)) return true;
    const py::sequence parts = reply;
    if (parts.size() != 3 && parts.size() != 4) return true;
    const auto copy = [&](py::handle array, const char* name, std::vector<double>& to) {
      const auto a = as_vector(array, what + ": " + name);
      to.assign(a.data(), a.data() + a.size());
    };
    copy(parts[0], "t", out.t);
    copy(parts[1], "y", out.y);
    copy(parts[2], "u", out.u);
    if (parts.size() == 4) out.diverged = py::bool_(parts[3]);
    return false;
  });
  if (bad_shape)
    throw std::invalid_argument(what + ": expected (t, y, u) or (t, y, u, diverged) back");
  try {
    complete_external_response(out, settings_);
  } catch (const std::invalid_argument& e) {
    throw std::invalid_argument(what + ": " + e.what());
  }
  return out;
}

}  // namespace uslc::python
