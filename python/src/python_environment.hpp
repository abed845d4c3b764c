#pragma once
//! Tuning from Python: an Environment whose experiments run in a Python function, and the guard
//! that carries Python exceptions (the function's own, KeyboardInterrupt from Ctrl-C) out of a
//! tune that runs with the GIL released.

#include <pybind11/pybind11.h>

#include <optional>
#include <stdexcept>
#include <string>

#include "uslc/tuning/environment.hpp"
#include "uslc/tuning/tuner.hpp"

namespace uslc::python {

namespace py = pybind11;

//! Thrown through the library once a Python error is held: ends the tune.
class PythonRaised : public std::runtime_error {
 public:
  PythonRaised() : std::runtime_error("a Python callback raised") {}
};

//! The first Python error of a tune. Every call into Python during the tune goes through call():
//! with the GIL taken, it checks for signals first (Ctrl-C between experiments) and keeps the
//! first exception; after one, every later call throws PythonRaised at once without running
//! Python. Once the tune has ended, rethrow() raises the kept exception (its traceback intact).
class PythonErrors {
 public:
  template <typename F>
  auto call(F&& f) -> decltype(f()) {
    if (error_) throw PythonRaised();
    py::gil_scoped_acquire gil;
    try {
      if (PyErr_CheckSignals() != 0) throw py::error_already_set();
      return f();
    } catch (py::error_already_set& e) {
      error_ = std::move(e);
      throw PythonRaised();
    }
  }
  bool failed() const { return error_.has_value(); }
  //! Raises the kept exception; the GIL must be held.
  void rethrow() {
    if (error_) {
      py::error_already_set e = std::move(*error_);
      error_.reset();
      throw e;
    }
  }

 private:
  std::optional<py::error_already_set> error_;
};

//! Experiments run by f(gains, experiment) -> (t, y, u) or (t, y, u, diverged): gains the
//! uslc.Gains tuple, experiment a dict of the protocol's settings (docs/PROTOCOL.md) with "id"
//! and "controller". The samples are checked and completed as a plant process's are
//! (complete_external_response); a bad reply raises std::invalid_argument (ValueError).
class PythonEnvironment : public Environment {
 public:
  //! gains_type: the class to build the gains argument from (kp, ki, kd, n).
  PythonEnvironment(py::object function, py::object gains_type, PidSettings controller,
                    ExperimentSettings settings, PythonErrors& errors);
  ~PythonEnvironment() override;
  StepResponse run(const PidGains& gains) override;  //!< called without the GIL
  const ExperimentSettings& settings() const override { return settings_; }
  const PidSettings& controller() const override { return controller_; }
  std::string describe() const override { return "Python function " + name_; }

 private:
  py::object function_, gains_type_;
  PidSettings controller_;
  ExperimentSettings settings_;
  PythonErrors& errors_;
  std::string name_;
};

}  // namespace uslc::python
