// Dataset rows: deterministic across thread counts and shards, labels consistent, spreads and
// augmentation within their bounds, CSV well formed.

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <sstream>

#include "uslc/training/dataset.hpp"
#include "uslc/training/dataset_reader.hpp"

namespace uslc {
namespace {

//! A small dataset with a reduced expert budget (the properties do not depend on it).
DatasetOptions small(std::size_t plants) {
  DatasetOptions o;
  o.seed = 17;
  o.plants = plants;
  o.rows_per_plant = 6;
  o.augmented_copies = 1;
  o.expert.random_starts = 16;
  o.expert.local_starts = 1;
  o.expert.local_evaluations = 30;
  o.expert.refine_evaluations = 20;
  o.expert.samples = 600;
  return o;
}

std::string csv_of(const std::vector<PlantRows>& plants, bool header = true) {
  std::string out = header ? dataset_csv_header() : "";
  for (const PlantRows& p : plants) append_dataset_csv(p, out);
  return out;
}

std::vector<std::string> split(const std::string& line) {
  std::vector<std::string> out;
  std::stringstream ss(line);
  for (std::string item; std::getline(ss, item, ',');) out.push_back(item);
  return out;
}

TEST(Dataset, ShardRangesAreContiguousDisjointAndComplete) {
  for (std::size_t plants : {1u, 7u, 10u, 101u}) {
    for (std::size_t count : {1u, 2u, 3u, 8u}) {
      std::size_t next = 0;
      for (std::size_t i = 0; i < count; ++i) {
        const ShardRange r = shard_range(plants, i, count);
        EXPECT_EQ(r.first, next);
        EXPECT_LE(r.first, r.last);
        next = r.last;
      }
      EXPECT_EQ(next, plants);
    }
  }
  EXPECT_THROW(shard_range(10, 2, 2), std::invalid_argument);
  EXPECT_THROW(shard_range(10, 0, 0), std::invalid_argument);
}

TEST(Dataset, SameRowsForAnyThreadCountAndSharding) {
  DatasetOptions o = small(6);
  o.threads = 1;
  const std::string one = csv_of(generate_dataset(o, {0, o.plants}));
  o.threads = 2;
  const std::string two = csv_of(generate_dataset(o, {0, o.plants}));
  EXPECT_EQ(one, two);
  // Three shards in order, the header kept once, concatenate to the whole.
  std::string sharded = dataset_csv_header();
  for (std::size_t i = 0; i < 3; ++i)
    sharded += csv_of(generate_dataset(o, shard_range(o.plants, i, 3)), false);
  EXPECT_EQ(sharded, one);
  // A single plant computed alone equals its rows in the whole.
  const PlantRows alone = make_plant_rows(4, o);
  EXPECT_NE(one.find(csv_of({alone}, false)), std::string::npos);
}

TEST(Dataset, LabelsSpreadsAndAugmentation) {
  const DatasetOptions o = small(5);
  const std::vector<PlantRows> plants = generate_dataset(o, {0, o.plants});
  ASSERT_EQ(plants.size(), 5u);
  for (const PlantRows& p : plants) {
    ASSERT_EQ(p.rows.size(), o.rows_per_plant * (1 + o.augmented_copies));
    const PidGains& best = p.expert.best;
    const std::array<double, 3> k_star = {best.kp, best.ki, best.kd};
    const DatasetRow* source = nullptr;
    for (const DatasetRow& r : p.rows) {
      const std::array<double, 3> k = {r.gains.kp, r.gains.ki, r.gains.kd};
      for (std::size_t j = 0; j < 3; ++j) {
        // ln K_i + d ln K = ln K*, and the paper's dK = K* - alpha K_i.
        EXPECT_NEAR(std::log(k[j]) + r.delta_log_k[j], std::log(k_star[j]), 1e-12);
        EXPECT_NEAR(r.delta_k[j], k_star[j] - o.alpha * k[j], 1e-12 * (1 + std::abs(k_star[j])));
        EXPECT_LE(std::abs(std::log10(k[j] / k_star[j])), o.max_spread_decades + 1e-12);
      }
      EXPECT_EQ(r.gains.n, best.n);
      for (double v : r.indicators) EXPECT_TRUE(std::isfinite(v));
      for (double v : r.features) EXPECT_TRUE(std::isfinite(v));
      EXPECT_TRUE(std::isfinite(r.cost));
      if (r.unstable) {
        EXPECT_EQ(r.regime, RowRegime::unstable);
      }
      if (!r.augmented) {
        source = &r;
        continue;
      }
      ASSERT_NE(source, nullptr);
      EXPECT_EQ(r.row, source->row);
      EXPECT_EQ(r.delta_log_k, source->delta_log_k);
      for (std::size_t j = 0; j < 4; ++j) {
        const double a = r.indicators[j], b = source->indicators[j];
        if (source->diverged) continue;
        EXPECT_LE(std::abs(a - b), o.augmentation * std::abs(b) + 1e-15) << j;
      }
    }
    // Row 0 is K* itself, and its cost is the expert's.
    const DatasetRow& first = p.rows.front();
    EXPECT_EQ(first.row, 0u);
    EXPECT_FALSE(first.augmented);
    EXPECT_EQ(first.gains.kp, best.kp);
    EXPECT_NEAR(first.cost, p.expert.best_cost, 1e-9);
    EXPECT_LT(first.cost, 0.05);
    for (double v : first.delta_log_k) EXPECT_EQ(v, 0.0);
  }
}

TEST(Dataset, SpreadReachesAggressiveAndSluggishGains) {
  DatasetOptions o = small(4);
  o.rows_per_plant = 40;
  o.augmented_copies = 0;
  int aggressive = 0, sluggish = 0, wide = 0;
  for (const PlantRows& p : generate_dataset(o, {0, o.plants})) {
    for (const DatasetRow& r : p.rows) {
      aggressive += r.regime == RowRegime::aggressive;
      sluggish += r.regime == RowRegime::sluggish;
      wide += std::abs(r.delta_log_k[0]) > std::log(10.0);
    }
  }
  EXPECT_GT(aggressive, 0);
  EXPECT_GT(sluggish, 0);
  EXPECT_GT(wide, 0);  // some gains more than a decade away from K*
}

TEST(Dataset, CsvIsWellFormed) {
  const DatasetOptions o = small(2);
  const std::vector<PlantRows> plants = generate_dataset(o, {0, o.plants});
  const std::string csv = csv_of(plants);
  std::stringstream ss(csv);
  std::string line;
  std::getline(ss, line);
  const std::vector<std::string> header = split(line);
  EXPECT_EQ(header.front(), "plant_id");
  EXPECT_EQ(header.back(), "dlnk_kd");
  for (std::string_view name : feature_names())
    EXPECT_NE(std::find(header.begin(), header.end(), std::string(name)), header.end()) << name;
  std::vector<std::string> sorted = header;  // every column name is unique
  std::sort(sorted.begin(), sorted.end());
  EXPECT_EQ(std::adjacent_find(sorted.begin(), sorted.end()), sorted.end());
  std::size_t lines = 0;
  while (std::getline(ss, line)) {
    const std::vector<std::string> fields = split(line);
    ASSERT_EQ(fields.size(), header.size());
    EXPECT_TRUE(family_from_name(fields[1]).has_value());
    ++lines;
  }
  EXPECT_EQ(lines, 2 * o.rows_per_plant * (1 + o.augmented_copies));
  // %.17g: the K* column parses back to the exact double.
  std::stringstream again(csv);
  std::getline(again, line);
  std::getline(again, line);
  const auto kp_column = std::find(header.begin(), header.end(), "kstar_kp") - header.begin();
  EXPECT_EQ(std::stod(split(line)[static_cast<std::size_t>(kp_column)]), plants[0].expert.best.kp);
}

// The reader takes back what the writer wrote, row for row, and names a bad line.
TEST(Dataset, ReaderReadsTheWrittenCsvAndRefusesBadLines) {
  const DatasetOptions o = small(1);
  const std::vector<PlantRows> plants = generate_dataset(o, {0, o.plants});
  const std::string csv = csv_of(plants);
  std::istringstream in(csv);
  const DatasetTable t = read_dataset_csv(in, "data.csv");
  const std::size_t rows = o.rows_per_plant * (1 + o.augmented_copies);
  ASSERT_EQ(t.features.rows(), static_cast<Eigen::Index>(rows));
  EXPECT_EQ(t.features.cols(), kFeatureCount);
  EXPECT_EQ(t.family.size(), rows);
  std::istringstream only(csv);
  EXPECT_EQ(read_dataset_csv(only, "data.csv", {"", t.family.front()}).features.rows(), 0);

  auto message = [](const std::string& text) {
    std::istringstream bad(text);
    try {
      read_dataset_csv(bad, "bad.csv");
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  EXPECT_EQ(message(""), "bad.csv: empty file");
  EXPECT_NE(message("plant_id,family\n1,x\n").find("bad.csv: no column '"), std::string::npos);
  const std::string header = csv.substr(0, csv.find('\n') + 1);
  EXPECT_NE(message(header + "1,2\n").find("bad.csv:2: 2 fields, the header has "), std::string::npos);
  std::string row = csv.substr(header.size(), csv.find('\n', header.size()) + 1 - header.size());
  const std::size_t last_comma = row.rfind(',');
  row = row.substr(0, last_comma + 1) + "1x\n";
  EXPECT_NE(message(header + row).find("bad.csv:2: column dlnk_kd is not a number: '1x'"), std::string::npos)
      << message(header + row);
}

TEST(Dataset, HistoryCsvHasOneLinePerEvaluation) {
  const DatasetOptions o = small(1);
  const PlantRows p = make_plant_rows(0, o);
  std::string log;
  append_expert_history_csv(p, log);
  EXPECT_EQ(static_cast<std::size_t>(std::count(log.begin(), log.end(), '\n')),
            p.expert.history.size());
}

TEST(Dataset, OptionsAreValidated) {
  DatasetOptions o = small(2);
  o.plants = 0;
  EXPECT_THROW(generate_dataset(o, {0, 0}), std::invalid_argument);
  o = small(2);
  EXPECT_THROW(generate_dataset(o, {0, 3}), std::invalid_argument);
  o.alpha = 2.0;
  EXPECT_THROW(generate_dataset(o, {0, 1}), std::invalid_argument);
}

TEST(Dataset, SizesAreHeldToTheirStatedMaxima) {
  const auto message = [](const DatasetOptions& o) -> std::string {
    try {
      o.validate();
    } catch (const std::invalid_argument& e) {
      return e.what();
    }
    return "";
  };
  DatasetOptions o = small(2);
  o.plants = 1'000'000'000'000;  // would have been a bad_alloc
  EXPECT_NE(message(o).find("plants must be in [1, 100000000], got 1000000000000"),
            std::string::npos);
  o = small(2);
  o.rows_per_plant = 1'000'000;
  EXPECT_NE(message(o).find("rows per plant must be in [1, 100000]"), std::string::npos);
  o = small(2);
  o.augmented_copies = 5000;
  EXPECT_NE(message(o).find("augmented copies must be <= 1000"), std::string::npos);
  o = small(2);
  o.plants = 10'000'000;
  o.rows_per_plant = 50;
  EXPECT_NE(message(o).find("= 1000000000 rows, more than 100000000"), std::string::npos);
  o.plants = 1'000'000;  // 1e8 rows: at the limit
  EXPECT_EQ(message(o), "");
}

}  // namespace
}  // namespace uslc
