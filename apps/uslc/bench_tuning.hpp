#pragma once
//! uslc bench tuning's options and batch, shared by its clean run (bench_tuning.cpp) and its
//! run under sensor effects (bench_tuning_noise.cpp, --noise / --drift / --quantum).

#include <filesystem>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "uslc/methods/noise_benchmark.hpp"
#include "uslc/tuning/case_file.hpp"
#include "uslc/tuning/tuner.hpp"

namespace uslc::cli {

struct BenchTuningOptions {
  bool json = false;
  std::string out;
  std::string plants;  // comma-separated name substrings
  bool quick = false;
  int budget = 0;                 // 0: 100, or 20 with --quick
  int reference_evaluations = 0;  // 0: 300, or 60 with --quick
  int threads = 0;
  std::string policy = "models/uslc-policy.json";
  std::string methods;                    // comma-separated subset
  std::string refinement;                 // uslc's refinement instead of the cases' (an ablation)
  std::optional<double> second_start;     // uslc's second-descent Kd factor (an ablation)
  std::optional<double> second_start_pi;  // and its Kp/Ki factor
  std::optional<int> descents;            // uslc's descents in all
  std::optional<int> model_proposals;     // uslc's model proposals in a row at most
  int peer_restarts = -1;  // Nelder-Mead's and BOBYQA's restarts (-1: until the budget is spent)
  std::string reference;   // an earlier run's JSON: its model optimisations instead of new ones
  SensorEffects sensor;    // any set: the run under sensor effects (bench_tuning_noise)
  int noise_seeds = 5;     // noise seeds 1..N of that run (1 if the effects are not random)
};

//! The batch's case files (cases/ah/*.toml sorted, then the paper's G1, G2A, G2B) whose case
//! name contains one of the comma-separated `plants` (all if empty), loaded. Throws UsageError
//! if none matches.
std::vector<std::pair<std::filesystem::path, TuningCase>> load_batch_cases(
    const std::string& plants);

//! --methods as methods (`fallback` if empty); throws UsageError for an unknown name.
std::vector<LearningMethod> chosen_methods(const std::string& list,
                                           const std::vector<LearningMethod>& fallback);

//! uslc's ablation options (--second-start, --descents, ...) applied to its tuner settings.
void apply_uslc_ablations(TunerSettings& settings, const BenchTuningOptions& o);

//! The run under sensor effects: every chosen method (default uslc alone) on every chosen plant,
//! clean and once per noise seed with the case's own budget and stops, scored on the clean plant.
int bench_tuning_noise(const BenchTuningOptions& o);

}  // namespace uslc::cli
