#pragma once
//! The offline dataset of eq. (2) and Algorithm 1: for every sampled plant, the expert's K* and
//! target phi*, then rows from current gains K_i spread around K* (log-normal, up to +-1.5
//! decades per gain), each with the paper indicators, the 12 policy features and both labels
//! (the paper's dK = K* - alpha K_i and the scale-free d ln K = ln K* - ln K_i), plus +-5 %
//! augmented copies of the indicators. Plant i's random numbers come from derive_seed(seed, i),
//! so rows do not depend on the number of threads or on sharding. See docs/TRAINING.md.

#include <array>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <string>
#include <string_view>
#include <vector>

#include "uslc/policy/features.hpp"
#include "uslc/training/expert.hpp"
#include "uslc/training/plant_families.hpp"

namespace uslc {

struct DatasetOptions {
  std::uint64_t seed = 1;                //!< the run's seed
  std::size_t plants = 100;              //!< plants in the whole (unsharded) dataset
  std::size_t rows_per_plant = 50;       //!< simulated rows per plant (row 0 is K* itself)
  std::size_t augmented_copies = 1;      //!< augmented copies of each simulated row
  //! Upper bounds validate() holds the sizes to (the rows of a run are held in memory).
  static constexpr std::size_t kMaxPlants = 100'000'000;
  static constexpr std::size_t kMaxRowsPerPlant = 100'000;
  static constexpr std::size_t kMaxAugmentedCopies = 1'000;
  static constexpr std::size_t kMaxRows = 100'000'000;  //!< plants x rows_per_plant x (1 + copies)
  double alpha = 0.1;                    //!< the paper's learning rate in dK = K* - alpha K_i
  double max_spread_decades = 1.5;       //!< |log10(K_i / K*)| per gain is at most this
  double augmentation = 0.05;            //!< d = (1 + delta) d_bar, delta ~ U[-this, +this]
  FamilyOptions families;                //!< the plant distribution
  ExpertOptions expert;                  //!< the expert's budget and bounds
  int threads = 0;                       //!< workers (0: all hardware threads)
  //! Throws std::invalid_argument naming the bad value.
  void validate() const;
};

//! Plants [first, last) of a dataset.
struct ShardRange {
  std::size_t first = 0;
  std::size_t last = 0;
};

//! Shard index of count: the contiguous block [index*plants/count, (index+1)*plants/count), so
//! the shards in index order concatenate to the whole dataset. Throws std::invalid_argument
//! unless count >= 1 and index < count.
ShardRange shard_range(std::size_t plants, std::size_t index, std::size_t count);

//! How a row's response compares with the target.
enum class RowRegime {
  near,        //!< within the bands below
  aggressive,  //!< overshoot > phi_sigma* + 0.05, or phi_tt < phi_tt* / 1.5
  sluggish,    //!< phi_tt > 1.5 phi_tt* or never reaching 95 %
  unstable     //!< closed loop unstable (closed_loop_unstable)
};

std::string_view regime_name(RowRegime regime) noexcept;

//! One row of eq. (2) with its context.
struct DatasetRow {
  std::size_t row = 0;     //!< index within the plant (augmented copies share their source's)
  bool augmented = false;  //!< an augmented copy (indicators times 1 + delta)
  bool unstable = false;   //!< closed loop unstable
  bool diverged = false;   //!< the experiment stopped early
  RowRegime regime = RowRegime::near;
  PidGains gains;          //!< K_i (N = the expert's)
  //! [phi_sigma, phi_e, phi_tr, phi_tt]: fraction, output units, [s], [s]. Always finite: a
  //! not-reached time is the window, a non-finite overshoot 5 and error -5 |r| (as features).
  std::array<double, 4> indicators{};
  double cost = 0.0;           //!< J(K_i; phi*), relative scale (what the expert minimised)
  double cost_absolute = 0.0;  //!< J(K_i; phi*), absolute scale (eq. 4-5 as in the paper)
  std::array<double, kFeatureCount> features{};  //!< compute_features
  std::array<double, 3> delta_k{};      //!< dK = K* - alpha K_i (paper label)
  std::array<double, 3> delta_log_k{};  //!< d ln K = ln K* - ln K_i (scale-free label)
};

//! Everything made for one plant.
struct PlantRows {
  std::size_t plant_id = 0;
  PlantFamily family = PlantFamily::first_order_delay;
  double time_scale = 0.0;  //!< [s]
  double gain = 0.0;        //!< the family's sampled gain K
  std::string description;  //!< PlantSample::description
  ExpertResult expert;      //!< K*, phi*, settings, history
  std::vector<DatasetRow> rows;
};

//! Plant plant_id of the dataset: sample, expert, rows. Deterministic in (seed, plant_id).
PlantRows make_plant_rows(std::size_t plant_id, const DatasetOptions& options);

//! Called after each plant with (plants done, plants in the range); from worker threads, one
//! call at a time.
using DatasetProgress = std::function<void(std::size_t, std::size_t)>;

//! Plants of range, in order, computed on options.threads workers.
std::vector<PlantRows> generate_dataset(const DatasetOptions& options, ShardRange range,
                                        const DatasetProgress& progress = {});

//! The CSV header line (with '\n'): context, gains, indicators, costs, features, labels.
std::string dataset_csv_header();

//! The CSV lines of one plant's rows (%.17g numbers), appended to out.
void append_dataset_csv(const PlantRows& plant, std::string& out);

//! The expert's evaluations as CSV: header plant_id,family,stage,evaluation,kp,ki,kd,n,objective.
std::string expert_history_csv_header();
void append_expert_history_csv(const PlantRows& plant, std::string& out);

}  // namespace uslc
