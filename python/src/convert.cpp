#include "convert.hpp"

#include <cmath>
#include <cstdint>
#include <stdexcept>

namespace uslc::python {

py::object to_python(const nlohmann::json& j, bool json_nulls) {
  using T = nlohmann::json::value_t;
  switch (j.type()) {
    case T::boolean:
      return py::bool_(j.get<bool>());
    case T::number_integer:
      return py::int_(j.get<std::int64_t>());
    case T::number_unsigned:
      return py::int_(j.get<std::uint64_t>());
    case T::number_float: {
      const double v = j.get<double>();
      if (json_nulls && !std::isfinite(v)) return py::none();
      return py::float_(v);
    }
    case T::string:
      return py::str(j.get_ref<const std::string&>());
    case T::array: {
      py::list list;
      for (const auto& x : j) list.append(to_python(x, json_nulls));
      return list;
    }
    case T::object: {
      py::dict dict;
      for (const auto& [key, x] : j.items()) dict[py::str(key)] = to_python(x, json_nulls);
      return dict;
    }
    default:
      return py::none();
  }
}

namespace {

std::string type_of(py::handle value) {
  return py::str(py::type::handle_of(value).attr("__name__"));
}

toml::array to_toml_array(py::handle sequence, const std::string& where);

//! Appends or inserts one converted value through `put`; false when the value is None.
template <typename Put>
bool convert_value(py::handle value, const std::string& where, Put&& put) {
  if (value.is_none()) return false;
  if (PyBool_Check(value.ptr())) {
    put(toml::value<bool>(value.cast<bool>()));
  } else if (PyLong_Check(value.ptr())) {
    std::int64_t v = 0;
    try {
      v = value.cast<std::int64_t>();
    } catch (const py::cast_error&) {
      throw std::invalid_argument(where + ": the integer " + std::string(py::str(value)) +
                                  " is too large");
    }
    put(toml::value<std::int64_t>(v));
  } else if (PyFloat_Check(value.ptr())) {
    put(toml::value<double>(value.cast<double>()));
  } else if (PyUnicode_Check(value.ptr())) {
    put(toml::value<std::string>(value.cast<std::string>()));
  } else if (PyDict_Check(value.ptr())) {
    put(to_toml_table(py::reinterpret_borrow<py::dict>(value), where));
  } else if (PyList_Check(value.ptr()) || PyTuple_Check(value.ptr())) {
    put(to_toml_array(value, where));
  } else if (py::hasattr(value, "tolist") && py::hasattr(value, "dtype")) {
    // numpy arrays and scalars: their Python equivalents
    if (!convert_value(value.attr("tolist")(), where, put)) return false;
  } else {
    throw std::invalid_argument(where + ": a " + type_of(value) + " cannot be a case value");
  }
  return true;
}

toml::array to_toml_array(py::handle sequence, const std::string& where) {
  toml::array array;
  std::size_t i = 0;
  for (py::handle item : sequence) {
    const std::string at = where + "[" + std::to_string(i++) + "]";
    if (item.is_none()) throw std::invalid_argument(at + ": None in an array");
    convert_value(item, at, [&](auto&& v) { array.push_back(std::move(v)); });
  }
  return array;
}

}  // namespace

toml::table to_toml_table(const py::dict& table, const std::string& where) {
  toml::table out;
  for (const auto& [key, value] : table) {
    if (!PyUnicode_Check(key.ptr()))
      throw std::invalid_argument(where + ": keys must be strings, got a " + type_of(key));
    const std::string name = key.cast<std::string>();
    const std::string at = where.empty() ? name : where + " " + name;
    convert_value(value, at, [&](auto&& v) { out.insert_or_assign(name, std::move(v)); });
  }
  return out;
}

py::array_t<double> to_numpy(std::vector<double>&& values) {
  auto* owned = new std::vector<double>(std::move(values));
  py::capsule owner(owned, [](void* p) { delete static_cast<std::vector<double>*>(p); });
  return py::array_t<double>(static_cast<py::ssize_t>(owned->size()), owned->data(), owner);
}

py::array_t<double, py::array::c_style | py::array::forcecast> as_vector(py::handle object,
                                                                         const std::string& what) {
  using Array = py::array_t<double, py::array::c_style | py::array::forcecast>;
  Array a = Array::ensure(object);
  if (!a) {
    PyErr_Clear();
    throw std::invalid_argument(what + ": expected an array of numbers, got a " + type_of(object));
  }
  if (a.ndim() != 1)
    throw std::invalid_argument(what + ": expected a 1-D array, got " + std::to_string(a.ndim()) +
                                " dimensions");
  return a;
}

}  // namespace uslc::python
