#pragma once
//! The evaluator's memory: the best trial of the current descent and the best of all (a later
//! descent starts from its own start, accepted whatever its merit, and keeps its own best).

#include <cmath>

#include "uslc/tuning/trial.hpp"

namespace uslc {

class Incumbent {
 public:
  //! The first trial of an episode: the best and the global best.
  explicit Incumbent(const Trial& first) : best_(first), global_(first) {}

  struct Verdict {
    bool improved = false;     //!< became the descent's best (what the proposing strategy is told)
    bool best_so_far = false;  //!< and is the best of all (CycleRecord::accepted)
  };
  //! Offers a trial: better merit than the descent's best, safe (not diverged, no constraint
  //! broken); a descent's start (fresh_start) is accepted unless it is unsafe. Under noise
  //! "better" is by more than the noise of the difference (hysteresis, as relay autotuners
  //! use): an equal or worse candidate then wins by luck one time in six, not one in two.
  Verdict offer(const Trial& trial, bool fresh_start) {
    const bool improved =
        !trial.diverged && !trial.unsafe && (fresh_start || beats(trial, best_));
    bool global = false;
    if (improved) {
      best_ = trial;
      global = beats(best_, global_) || best_.merit == global_.merit;
      if (global) global_ = best_;
    }
    return {improved, global};
  }
  //! Goes on from the best of all (the restarts after the descents, and the stop).
  void return_to_global() { best_ = global_; }

  const Trial& best() const { return best_; }
  //! a's merit is below b's by more than the noise of their difference (0 noise-free).
  static bool beats(const Trial& a, const Trial& b) {
    return a.merit < b.merit - std::hypot(a.cost_std, b.cost_std);
  }
  const Trial& global() const { return global_; }

 private:
  Trial best_, global_;
};

}  // namespace uslc
