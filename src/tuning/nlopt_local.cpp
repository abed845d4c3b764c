#include "uslc/tuning/nlopt_local.hpp"

namespace uslc {

NloptLocal::NloptLocal(AskTellOptimiser::Algorithm algorithm, const LogBox& box, double step,
                       double xtol, const Trial& best)
    : optimiser_(algorithm, best.sample.x, box.lo, box.hi, step, xtol),
      name_(algorithm == AskTellOptimiser::Algorithm::bobyqa ? Refiner::bobyqa
                                                             : Refiner::nelder_mead) {
  std::array<double, 3> first{};
  if (optimiser_.ask(first) && first == best.sample.x) optimiser_.tell(best.merit);
}

std::optional<Proposal> NloptLocal::propose(const History& history) {
  std::array<double, 3> x{};
  if (!optimiser_.ask(x)) return std::nullopt;
  const PidGains& best = history.incumbent.best().gains;
  return Proposal{gains_at(best, x), best, Move::refine, 0.0, name_, {}};
}

}  // namespace uslc
