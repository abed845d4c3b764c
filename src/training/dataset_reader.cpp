#include "uslc/training/dataset_reader.hpp"

#include <array>
#include <map>
#include <sstream>
#include <stdexcept>

#include "uslc/policy/features.hpp"
#include "uslc/support/shown_input.hpp"

namespace uslc {
namespace {

//! A line without its end: "\n" or "\r\n" (a dataset edited on Windows).
bool read_line(std::istream& in, std::string& line) {
  if (!std::getline(in, line)) return false;
  if (!line.empty() && line.back() == '\r') line.pop_back();
  return true;
}

std::vector<std::string> split(const std::string& line) {
  std::vector<std::string> out;
  std::string cell;
  std::istringstream in(line);
  while (std::getline(in, cell, ',')) out.push_back(cell);
  if (!line.empty() && line.back() == ',') out.emplace_back();
  return out;
}

}  // namespace

DatasetTable read_dataset_csv(std::istream& in, std::string_view source,
                              const DatasetFilter& filter) {
  const std::string path(source);
  std::string line;
  if (!read_line(in, line)) throw std::invalid_argument(path + ": empty file");
  const std::vector<std::string> header = split(line);
  std::map<std::string, std::size_t> column;
  for (std::size_t i = 0; i < header.size(); ++i) {
    // Two columns of one name: which one is meant cannot be known.
    if (!column.emplace(header[i], i).second)
      throw std::invalid_argument(
          path + ": the header names the column '" + shown_input(header[i]) + "' twice (columns " +
          std::to_string(column[header[i]] + 1) + " and " + std::to_string(i + 1) + ")");
  }
  auto index = [&](const std::string& name) {
    const auto it = column.find(name);
    if (it == column.end())
      throw std::invalid_argument(path + ": no column '" + name + "' (not a uslc dataset?)");
    return it->second;
  };
  std::vector<std::size_t> feature_columns;
  for (std::string_view n : feature_names()) feature_columns.push_back(index(std::string(n)));
  const std::size_t log_columns[3] = {index("dlnk_kp"), index("dlnk_ki"), index("dlnk_kd")};
  const std::size_t paper_columns[3] = {index("dk_kp"), index("dk_ki"), index("dk_kd")};
  const std::size_t family_column = index("family"), augmented_column = index("augmented");

  std::vector<std::array<double, kFeatureCount + 6>> rows;
  DatasetTable t;
  for (std::size_t number = 2; read_line(in, line); ++number) {
    if (line.empty()) continue;
    const std::string at = path + ":" + std::to_string(number) + ": ";
    const std::vector<std::string> cells = split(line);
    if (cells.size() != header.size())
      throw std::invalid_argument(at + std::to_string(cells.size()) + " fields, the header has " +
                                  std::to_string(header.size()));
    const std::string& fam = cells[family_column];
    t.families_in_file.insert(fam);
    if (!filter.only_family.empty() && fam != filter.only_family) continue;
    if (!filter.exclude_family.empty() && fam == filter.exclude_family) continue;
    std::array<double, kFeatureCount + 6> v{};
    auto parse = [&](std::size_t c) {
      try {
        std::size_t used = 0;
        const double x = std::stod(cells[c], &used);
        if (used != cells[c].size()) throw std::invalid_argument("trailing");
        return x;
      } catch (const std::exception&) {
        throw std::invalid_argument(at + "column " + shown_input(header[c]) +
                                    " is not a number: '" + shown_input(cells[c]) + "'");
      }
    };
    for (int f = 0; f < kFeatureCount; ++f) v[f] = parse(feature_columns[f]);
    for (int k = 0; k < 3; ++k) v[kFeatureCount + k] = parse(log_columns[k]);
    for (int k = 0; k < 3; ++k) v[kFeatureCount + 3 + k] = parse(paper_columns[k]);
    rows.push_back(v);
    t.family.push_back(fam);
    t.augmented.push_back(cells[augmented_column] == "1" || cells[augmented_column] == "true");
  }
  const auto n = static_cast<Eigen::Index>(rows.size());
  t.features.resize(n, kFeatureCount);
  t.log_labels.resize(n, 3);
  t.paper_labels.resize(n, 3);
  for (Eigen::Index i = 0; i < n; ++i) {
    for (int f = 0; f < kFeatureCount; ++f) t.features(i, f) = rows[i][f];
    for (int k = 0; k < 3; ++k) {
      t.log_labels(i, k) = rows[i][kFeatureCount + k];
      t.paper_labels(i, k) = rows[i][kFeatureCount + 3 + k];
    }
  }
  return t;
}

}  // namespace uslc
