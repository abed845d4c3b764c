#include "uslc/tuning/trial.hpp"

namespace uslc {

std::string_view to_string(Move move) {
  switch (move) {
    case Move::policy:
      return "policy";
    case Move::explore:
      return "explore";
    case Move::refine:
      return "refine";
    case Move::restart:
      return "restart";
    case Move::model:
      return "model";
    case Move::hold:
      return "hold";
    case Move::grow:
      return "grow";
    case Move::nelder_mead:
      return "nelder-mead";
    case Move::bobyqa:
      return "bobyqa";
    case Move::random:
      return "random";
    case Move::step_test:
      return "step-test";
    case Move::ziegler_nichols:
      return "ziegler-nichols";
    case Move::simc:
      return "simc";
    case Move::amigo:
      return "amigo";
    case Move::mrac:
      return "mrac";
  }
  return "?";
}

std::string_view to_string(Refiner refiner) {
  switch (refiner) {
    case Refiner::none:
      return "";
    case Refiner::least_squares:
      return "least-squares";
    case Refiner::nelder_mead:
      return "nelder-mead";
    case Refiner::bobyqa:
      return "bobyqa";
  }
  return "?";
}

}  // namespace uslc
