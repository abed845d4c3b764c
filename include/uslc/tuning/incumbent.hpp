#pragma once
//! The evaluator's memory: the best trial of the current descent and the best of all (a later
//! descent starts from its own start, accepted whatever its merit, and keeps its own best).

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
  //! broken); a descent's start (fresh_start) is accepted unless it is unsafe.
  Verdict offer(const Trial& trial, bool fresh_start) {
    const bool improved =
        !trial.diverged && !trial.unsafe && (fresh_start || trial.merit < best_.merit);
    if (improved) {
      best_ = trial;
      if (best_.merit < global_.merit) global_ = best_;
    }
    return {improved, improved && best_.merit <= global_.merit};
  }
  //! Goes on from the best of all (the restarts after the descents, and the stop).
  void return_to_global() { best_ = global_; }

  const Trial& best() const { return best_; }
  const Trial& global() const { return global_; }

 private:
  Trial best_, global_;
};

}  // namespace uslc
