#pragma once
//! Conversions between Python objects and the library's: JSON results to dicts, keyword tables to
//! TOML tables (read by the case reader), sample vectors to numpy arrays without a copy.

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <toml++/toml.h>

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace uslc::python {

namespace py = pybind11;

//! A JSON value as Python objects. With json_nulls, non-finite numbers become None, as they are
//! null in the CLI's --json output (so a result compares equal to the CLI's parsed JSON).
py::object to_python(const nlohmann::json& value, bool json_nulls = true);

//! A dict of case keys as a TOML table: bool, int, float (numpy scalars too), str, dict, list,
//! tuple and numpy arrays; a None value leaves the key out (its default applies). `where` names
//! the table in messages ("[controller]"). Throws std::invalid_argument for keys that are not
//! strings and values of other types.
toml::table to_toml_table(const py::dict& table, const std::string& where);

//! The vector as a 1-D numpy array owning its buffer (moved, not copied).
py::array_t<double> to_numpy(std::vector<double>&& values);

//! A 1-D array of doubles: the object's own buffer when it is one (contiguous float64), else
//! converted. Throws std::invalid_argument naming `what` when it is not numeric or not 1-D.
py::array_t<double, py::array::c_style | py::array::forcecast> as_vector(py::handle object,
                                                                         const std::string& what);

}  // namespace uslc::python
