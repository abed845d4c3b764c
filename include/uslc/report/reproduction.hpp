#pragma once
//! docs/REPRODUCTION.md: what Section 5 of the paper reports for its cases beside what uslc
//! measures on the same cases, with the figures, and the targets met or missed.

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

#include "uslc/tuning/tuner.hpp"

namespace uslc {

//! What the paper reports for one of its cases; a value it does not report is absent.
struct PaperReport {
  std::string source;                   //!< where the numbers are, e.g. "Section 5.1.1, Figure 4"
  std::string initial;                  //!< the initial gains the paper gives, as text
  std::optional<double> overshoot;      //!< of the learned controller [%]
  std::optional<double> rise_time;      //!< [s]
  std::optional<double> settling_time;  //!< [s]
  std::optional<double> max_overshoot_during_learning;  //!< [%]
  std::optional<int> cycles;            //!< learning cycles to the learned controller
  std::string note;                     //!< how to read the numbers
  //! The paper's figures of responses, cost, predicted update and gains per cycle (0: none).
  std::array<int, 4> figures{};
};

//! The paper's report for a case of cases/ by its name (g1-paper, g1-90-10-10, g1-10-1-1, g2a,
//! g2b, morphing, pendulum); nullopt for any other name.
std::optional<PaperReport> paper_report(std::string_view case_name);

//! One case as uslc ran it.
struct ReproducedCase {
  std::string name;         //!< the case's name
  std::string description;  //!< the case's description
  std::string case_file;    //!< as named in the doc, e.g. cases/g1-paper.toml
  double threshold = 0.0;   //!< J* of the case
  TuningResult result;      //!< responses may be dropped
  double wall_seconds = 0.0;  //!< run_case wall time (the tune alone, no report)
  std::string report_dir;   //!< the case's tune report, relative to the doc
  bool surface = false;     //!< the report has the cost surface (surface.svg)
};

//! The tuner over seeds 1..seeds of a biased case (the [plant] seed drawing the 20% bias).
struct SeedSweep {
  std::string name;
  int seeds = 0;
  int converged = 0;                    //!< success: best J <= J* or the target met in budget
  std::vector<std::uint64_t> failed;    //!< seeds that did not converge
  double median_best_cost = 0.0;
  double median_overshoot = 0.0;        //!< standard overshoot of the best [%]
  double worst_overshoot = 0.0;         //!< [%]
  int overshoot_within_2pct = 0;        //!< seeds whose best overshoot is <= 2 %
};

//! USLC against Nelder-Mead on one case, both through the same Environment and budget.
struct NelderMeadComparison {
  std::string name;
  int nm_experiments = 0;        //!< Nelder-Mead's experiments (the budget, normally 100)
  double nm_best_cost = 0.0;     //!< the best J Nelder-Mead reached in them
  std::string nm_stop;           //!< Nelder-Mead's stop reason
  bool nm_converged = false;     //!< it reached the case's goal (J <= J* or the target met)
  int uslc_experiments = 0;      //!< experiments USLC ran
  double uslc_best_cost = 0.0;
  std::string uslc_stop;
  bool uslc_converged = false;
  //! The first experiment (1-based count) after which USLC's best J <= nm_best_cost; nullopt
  //! if it never got there.
  std::optional<int> uslc_experiments_to_nm_cost;
  //! Experiments each took to the case's goal in a run with the case's stop rules (nullopt: not
  //! reached); the fields above come from runs of the whole budget without early stops.
  std::optional<int> uslc_experiments_to_goal, nm_experiments_to_goal;
};

struct Reproduction {
  std::string command;    //!< the command that wrote the doc
  std::string date;       //!< UTC
  std::string commit;     //!< of the source tree, or "unknown"
  std::string machine;    //!< CPU, cores, OS
  double load_average = -1.0;  //!< 1-minute load average at the start (-1: unknown)
  int cpus = 0;
  std::vector<ReproducedCase> cases;
  std::vector<SeedSweep> sweeps;
  std::vector<NelderMeadComparison> nelder_mead;
  std::string nelder_mead_error;  //!< why the comparison was not measured (empty: it was)
  //! The speed figure: median wall time of full tunes of g1-paper (absent: not run).
  std::optional<double> g1_tune_seconds;
  int g1_tune_cycles = 0;
  bool filtered = false;  //!< only some cases were run (--cases)
};

//! Success over seeds as defined above; results must be of the same case.
SeedSweep summarize_seeds(std::string name, const std::vector<TuningResult>& results);

//! The comparison of one case from the two runs.
NelderMeadComparison compare_with_nelder_mead(std::string name, const TuningResult& uslc,
                                              const TuningResult& nelder_mead);

//! Median over the cases of uslc_experiments_to_nm_cost / nm_experiments (a case USLC never
//! brought to Nelder-Mead's cost counts as +inf); nullopt without cases.
std::optional<double> median_experiment_ratio(const std::vector<NelderMeadComparison>& cases);

//! The whole of docs/REPRODUCTION.md.
std::string reproduction_markdown(const Reproduction& r);

//! The measured numbers of the doc as JSON (reproduction.json beside it), for scripts and tests.
nlohmann::json reproduction_json(const Reproduction& r);

}  // namespace uslc
