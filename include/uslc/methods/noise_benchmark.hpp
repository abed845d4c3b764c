#pragma once
//! What sensor imperfections do to what a method learns (uslc bench tuning --noise; issue 20's
//! measurement, docs/TUNING.md "Measurement noise"): a case is tuned clean and under the sensor
//! effects once per noise seed; the gains learned under them are scored on the clean plant over
//! the window the clean run ended on (learning grows its window while its best has not settled),
//! and divided by the clean run's own gains scored the same way.

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "uslc/methods/case_runner.hpp"

namespace uslc {

//! The sensor of a noisy run, in terms of each case (so one setting means the same on every
//! plant). All zero: a clean run.
struct SensorEffects {
  double noise = 0.0;       //!< noise std, a fraction of |amplitude|
  double noise_time = 0.0;  //!< > 0: coloured noise, its time constant a fraction of the window
  double drift = 0.0;       //!< the drift over the window, a fraction of |amplitude| (either sign)
  double quantum = 0.0;     //!< the resolution, a fraction of |amplitude|
  //! Whether runs differ by the noise seed (only the noise is random).
  bool random() const { return noise > 0.0; }
  bool any() const { return noise > 0.0 || drift != 0.0 || quantum > 0.0; }
};

//! The case with these effects in its [experiment] (in place of its own), the noise seeded so.
TuningCase with_sensor_effects(TuningCase tuning_case, const SensorEffects& effects,
                               std::uint64_t noise_seed);

//! The case's J (its targets, weights and indicator set, as uslc step --case scores it) of these
//! gains on its plant with a perfect sensor, over `window` seconds after the step. +inf for a
//! response that diverged.
double clean_plant_cost(const TuningCase& tuning_case, const PidGains& gains, double window);

//! A run under the sensor effects, scored on the clean plant.
struct NoisyRun {
  std::uint64_t noise_seed = 0;
  PidGains gains;           //!< what it learned (its best)
  int experiments = 0;      //!< verification included
  double clean_cost = 0.0;  //!< clean_plant_cost of its gains on the clean run's window
  double ratio = 0.0;       //!< clean_cost / the clean run's
  std::string stop;         //!< its stop reason
  int aborted = 0, unsafe = 0;
};

//! One case and method: the clean run and the noisy ones.
struct NoiseOutcome {
  PidGains clean_gains;
  int clean_experiments = 0;
  double window = 0.0;      //!< the clean run's final learning window [s]
  double clean_cost = 0.0;  //!< the clean run's gains, clean_plant_cost on that window
  std::vector<NoisyRun> runs;
  double median_ratio() const;
  double worst_ratio() const;
  double median_experiments() const;
};

//! Scores the runs of one case: noisy[i] ran with noise_seeds[i].
NoiseOutcome score_noise_runs(const TuningCase& tuning_case, const TuningResult& clean,
                              const std::vector<TuningResult>& noisy,
                              const std::vector<std::uint64_t>& noise_seeds);

//! Over cases: the median and geometric mean of each case's median ratio, the worst case's
//! (index into the outcomes), and the median of each case's median experiments.
struct NoiseSummary {
  std::size_t cases = 0;
  double median_ratio = 0.0, geometric_mean_ratio = 0.0, worst_ratio = 0.0;
  std::size_t worst_case = 0;
  double median_experiments = 0.0;
};
NoiseSummary summarise_noise(const std::vector<const NoiseOutcome*>& outcomes);

}  // namespace uslc
