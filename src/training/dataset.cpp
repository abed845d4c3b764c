#include "uslc/training/dataset.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <mutex>
#include <random>
#include <stdexcept>

#include "uslc/experiment/batch.hpp"
#include "uslc/metrics/evaluation.hpp"

namespace uslc {
namespace {

// Sub-streams of one plant's seed.
constexpr std::uint64_t kPlantStream = 0;
constexpr std::uint64_t kExpertStream = 1;
constexpr std::uint64_t kRowStream = 2;

std::array<double, 4> finite_indicators(const PaperIndicators& p, double window, double amplitude) {
  return {std::isfinite(p.overshoot) ? p.overshoot : 5.0,
          std::isfinite(p.error) ? p.error : -5.0 * std::abs(amplitude),
          p.rise_time && std::isfinite(*p.rise_time) ? *p.rise_time : window,
          p.settling_time && std::isfinite(*p.settling_time) ? *p.settling_time : window};
}

RowRegime regime_of(const StepEvaluation& e, bool unstable, const PaperTarget& target) {
  if (unstable) return RowRegime::unstable;
  const double os = std::isfinite(e.paper.overshoot) ? e.paper.overshoot : 5.0;
  if (os > target.overshoot + 0.05) return RowRegime::aggressive;
  if (!e.paper.settling_time || *e.paper.settling_time > 1.5 * target.settling_time)
    return RowRegime::sluggish;
  if (*e.paper.settling_time < target.settling_time / 1.5) return RowRegime::aggressive;
  return RowRegime::near;
}

void append_number(std::string& out, double v) {
  char buffer[32];
  const int n = std::snprintf(buffer, sizeof buffer, "%.17g", v);
  out.append(buffer, static_cast<std::size_t>(n));
}

void append_field(std::string& out, double v) {
  out += ',';
  append_number(out, v);
}

const char* mode_name(ControllerMode mode) {
  return mode == ControllerMode::continuous ? "continuous" : "discrete";
}

}  // namespace

void DatasetOptions::validate() const {
  const auto require = [](bool ok, const std::string& what) {
    if (!ok) throw std::invalid_argument("dataset: " + what);
  };
  require(
      plants >= 1 && plants <= kMaxPlants,
      "plants must be in [1, " + std::to_string(kMaxPlants) + "], got " + std::to_string(plants));
  require(rows_per_plant >= 1 && rows_per_plant <= kMaxRowsPerPlant,
          "rows per plant must be in [1, " + std::to_string(kMaxRowsPerPlant) + "], got " +
              std::to_string(rows_per_plant));
  require(augmented_copies <= kMaxAugmentedCopies,
          "augmented copies must be <= " + std::to_string(kMaxAugmentedCopies) + ", got " +
              std::to_string(augmented_copies));
  const double rows = static_cast<double>(plants) * static_cast<double>(rows_per_plant) *
                      (1.0 + static_cast<double>(augmented_copies));
  require(rows <= static_cast<double>(kMaxRows),
          "plants x rows per plant x (1 + augmented copies) = " +
              std::to_string(static_cast<long long>(rows)) + " rows, more than " +
              std::to_string(kMaxRows));
  require(std::isfinite(alpha) && alpha >= 0.0 && alpha <= 1.0,
          "alpha must be in [0, 1], got " + std::to_string(alpha));
  require(std::isfinite(max_spread_decades) && max_spread_decades >= 0.0,
          "max_spread_decades must be >= 0, got " + std::to_string(max_spread_decades));
  require(std::isfinite(augmentation) && augmentation >= 0.0 && augmentation < 1.0,
          "augmentation must be in [0, 1), got " + std::to_string(augmentation));
  require(threads >= 0, "threads must be >= 0, got " + std::to_string(threads));
  families.validate();
  expert.validate();
}

ShardRange shard_range(std::size_t plants, std::size_t index, std::size_t count) {
  if (count == 0) throw std::invalid_argument("shard: the shard count must be >= 1");
  if (index >= count) {
    throw std::invalid_argument("shard: index " + std::to_string(index) +
                                " must be smaller than the count " + std::to_string(count));
  }
  // floor(plants * i / count) without overflow of plants * i.
  const auto edge = [&](std::size_t i) {
    return (plants / count) * i + ((plants % count) * i) / count;
  };
  return {edge(index), edge(index + 1)};
}

std::string_view regime_name(RowRegime regime) noexcept {
  switch (regime) {
    case RowRegime::near: return "near";
    case RowRegime::aggressive: return "aggressive";
    case RowRegime::sluggish: return "sluggish";
    case RowRegime::unstable: return "unstable";
  }
  return "unknown";
}

PlantRows make_plant_rows(std::size_t plant_id, const DatasetOptions& options) {
  const std::uint64_t plant_seed = derive_seed(options.seed, plant_id);
  std::mt19937_64 plant_rng(derive_seed(plant_seed, kPlantStream));
  const PlantSample sample = sample_plant(plant_rng, options.families);

  PlantRows out;
  out.plant_id = plant_id;
  out.family = sample.family;
  out.time_scale = sample.time_scale;
  out.gain = sample.gain;
  out.description = sample.description;
  out.expert = run_expert(sample, derive_seed(plant_seed, kExpertStream), options.expert);
  const ExpertResult& ex = out.expert;
  const ExperimentSettings& settings = ex.settings;
  const PidGains& best = ex.best;
  const double window = settings.duration - settings.t0;
  const FeatureContext context{ex.target, window, settings.amplitude};
  CostOptions absolute = ex.cost;
  absolute.scale = CostScale::absolute;
  absolute.target.error = ex.target.error * settings.amplitude;

  std::mt19937_64 rng(derive_seed(plant_seed, kRowStream));
  std::uniform_real_distribution<double> spread(0.0, options.max_spread_decades / 2.0);
  std::normal_distribution<double> normal(0.0, 1.0);
  std::uniform_real_distribution<double> jitter(-options.augmentation, options.augmentation);
  const double limit = options.max_spread_decades;
  const std::array<double, 3> k_star = {best.kp, best.ki, best.kd};

  StepResponse response;
  out.rows.reserve(options.rows_per_plant * (1 + options.augmented_copies));
  for (std::size_t r = 0; r < options.rows_per_plant; ++r) {
    // Row 0 is K* itself; the others are log-normal around it with a spread of their own.
    std::array<double, 3> offset{};  // decades
    const double sigma = spread(rng);
    for (double& o : offset) o = std::clamp(sigma * normal(rng), -limit, limit);
    if (r == 0) offset = {0.0, 0.0, 0.0};
    DatasetRow row;
    row.row = r;
    row.gains = best;
    row.gains.kp = best.kp * std::pow(10.0, offset[0]);
    row.gains.ki = best.ki * std::pow(10.0, offset[1]);
    row.gains.kd = best.kd * std::pow(10.0, offset[2]);
    const std::array<double, 3> k = {row.gains.kp, row.gains.ki, row.gains.kd};
    for (std::size_t j = 0; j < 3; ++j) {
      row.delta_k[j] = k_star[j] - options.alpha * k[j];
      row.delta_log_k[j] = std::log(k_star[j]) - std::log(k[j]);
    }

    PidSettings pid;
    pid.gains = row.gains;
    run_step_experiment(sample.plant, pid, settings, response);
    EvaluationOptions eval;
    eval.cost = ex.cost;
    const StepEvaluation e = evaluate_response(response.sampled(), eval);
    row.diverged = response.diverged;
    row.unstable = closed_loop_unstable(sample, row.gains, response);
    row.regime = regime_of(e, row.unstable, ex.target);
    row.indicators = finite_indicators(e.paper, window, settings.amplitude);
    row.cost = e.cost;
    row.cost_absolute = paper_cost(e.paper, absolute);
    compute_features(e, row.diverged, row.gains, context, row.features);
    out.rows.push_back(row);

    // Algorithm 1's preprocessing: d = (1 + delta) d_bar on each indicator.
    for (std::size_t c = 0; c < options.augmented_copies; ++c) {
      StepEvaluation a = e;
      a.paper.overshoot *= 1.0 + jitter(rng);
      a.paper.error *= 1.0 + jitter(rng);
      const double d_rise = jitter(rng);
      const double d_settle = jitter(rng);
      if (a.paper.rise_time) *a.paper.rise_time *= 1.0 + d_rise;
      if (a.paper.settling_time) *a.paper.settling_time *= 1.0 + d_settle;
      DatasetRow copy = row;
      copy.augmented = true;
      copy.indicators = finite_indicators(a.paper, window, settings.amplitude);
      copy.cost = paper_cost(a.paper, ex.cost);
      copy.cost_absolute = paper_cost(a.paper, absolute);
      compute_features(a, row.diverged, row.gains, context, copy.features);
      out.rows.push_back(copy);
    }
  }
  return out;
}

std::vector<PlantRows> generate_dataset(const DatasetOptions& options, ShardRange range,
                                        const DatasetProgress& progress) {
  options.validate();
  if (range.first > range.last || range.last > options.plants) {
    throw std::invalid_argument("dataset: plant range [" + std::to_string(range.first) + ", " +
                                std::to_string(range.last) + ") is outside [0, " +
                                std::to_string(options.plants) + ")");
  }
  const std::size_t count = range.last - range.first;
  std::vector<PlantRows> out(count);
  std::mutex progress_mutex;
  std::size_t done = 0;
  parallel_for(
      count,
      [&](std::size_t i) {
        out[i] = make_plant_rows(range.first + i, options);
        if (progress) {
          std::lock_guard lock(progress_mutex);
          progress(++done, count);
        }
      },
      options.threads);
  return out;
}

std::string dataset_csv_header() {
  std::string h =
      "plant_id,family,time_scale,gain,mode,filter_n,duration,sample_time,"
      "target_overshoot,target_error,target_rise_time,target_settling_time,"
      "kstar_kp,kstar_ki,kstar_kd,kstar_cost,"
      "row,augmented,unstable,run_diverged,regime,kp,ki,kd,"
      "phi_sigma,phi_e,phi_tr,phi_tt,cost,cost_absolute";
  for (std::string_view name : feature_names()) {
    h += ',';
    h += name;
  }
  h += ",dk_kp,dk_ki,dk_kd,dlnk_kp,dlnk_ki,dlnk_kd\n";
  return h;
}

void append_dataset_csv(const PlantRows& p, std::string& out) {
  const ExpertResult& ex = p.expert;
  std::string prefix = std::to_string(p.plant_id);
  prefix += ',';
  prefix += family_name(p.family);
  append_field(prefix, p.time_scale);
  append_field(prefix, p.gain);
  prefix += ',';
  prefix += mode_name(ex.settings.mode);
  append_field(prefix, ex.best.n);
  append_field(prefix, ex.settings.duration);
  append_field(prefix, ex.settings.sample_time);
  append_field(prefix, ex.target.overshoot);
  append_field(prefix, ex.target.error);
  append_field(prefix, ex.target.rise_time);
  append_field(prefix, ex.target.settling_time);
  append_field(prefix, ex.best.kp);
  append_field(prefix, ex.best.ki);
  append_field(prefix, ex.best.kd);
  append_field(prefix, ex.best_cost);
  for (const DatasetRow& r : p.rows) {
    out += prefix;
    out += ',';
    out += std::to_string(r.row);
    out += r.augmented ? ",1" : ",0";
    out += r.unstable ? ",1" : ",0";
    out += r.diverged ? ",1," : ",0,";
    out += regime_name(r.regime);
    append_field(out, r.gains.kp);
    append_field(out, r.gains.ki);
    append_field(out, r.gains.kd);
    for (double v : r.indicators) append_field(out, v);
    append_field(out, r.cost);
    append_field(out, r.cost_absolute);
    for (double v : r.features) append_field(out, v);
    for (double v : r.delta_k) append_field(out, v);
    for (double v : r.delta_log_k) append_field(out, v);
    out += '\n';
  }
}

std::string expert_history_csv_header() {
  return "plant_id,family,stage,evaluation,kp,ki,kd,n,objective\n";
}

void append_expert_history_csv(const PlantRows& p, std::string& out) {
  std::size_t i = 0;
  for (const ExpertIterate& it : p.expert.history) {
    out += std::to_string(p.plant_id);
    out += ',';
    out += family_name(p.family);
    out += ',';
    out += std::to_string(it.stage);
    out += ',';
    out += std::to_string(i++);
    append_field(out, it.gains.kp);
    append_field(out, it.gains.ki);
    append_field(out, it.gains.kd);
    append_field(out, it.gains.n);
    append_field(out, it.objective);
    out += '\n';
  }
}

}  // namespace uslc
