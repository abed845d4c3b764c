// Fuzz target: the nonlinear-expression compiler (muParser f(x1, x2, t) of class-(1) plants,
// docs/PLANTS.md): an expression either compiles or is refused with std::invalid_argument; a
// compiled one, and its copy (a fresh parser), evaluates anywhere without crashing.

#include <cstddef>
#include <cstdint>
#include <memory>
#include <stdexcept>
#include <string>

#include "uslc/plant/nonlinear_plant.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  std::unique_ptr<uslc::SecondOrderPlant> plant;
  try {
    plant = uslc::make_expression_plant(text, 1.0);
  } catch (const std::invalid_argument&) {
    return 0;
  }
  const std::unique_ptr<uslc::ContinuousPlant> copy = plant->clone();
  const double points[][3] = {{0, 0, 0}, {1, -2, 0.5}, {-1e300, 1e300, 1e9}};
  for (const auto& p : points) {
    double dxdt[2];
    plant->derivative(p, 1.0, p[2], dxdt);
    copy->derivative(p, -1.0, p[2], dxdt);
  }
  return 0;
}
