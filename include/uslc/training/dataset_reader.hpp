#pragma once
//! Reads a dataset CSV (uslc dataset's output, dataset.hpp) into the matrices training needs.
//! The text comes from anyone: every line and number is checked, and a bad one is named.

#include <Eigen/Core>
#include <istream>
#include <set>
#include <string>
#include <string_view>
#include <vector>

namespace uslc {

//! The columns of a dataset CSV that training needs, plus the family of each row.
struct DatasetTable {
  Eigen::MatrixXd features;      //!< rows x kFeatureCount
  Eigen::MatrixXd log_labels;    //!< d ln K
  Eigen::MatrixXd paper_labels;  //!< dK = K* - alpha K
  std::vector<std::string> family;
  std::vector<bool> augmented;
  std::set<std::string> families_in_file;  //!< every family of the file, filtered rows too
};

//! Rows of one family only (only_family), or of all but one (exclude_family); empty: no filter.
struct DatasetFilter {
  std::string only_family;
  std::string exclude_family;
};

//! Parses the CSV text of `in` (lines end in "\n" or "\r\n"); source names it in messages
//! ("<source>:<line>: <problem>", inputs cut to 80 characters). Throws std::invalid_argument for
//! an empty text, a column named twice or missing, a line whose field count differs from the
//! header's, or a field that is not a number.
DatasetTable read_dataset_csv(std::istream& in, std::string_view source,
                              const DatasetFilter& filter = {});

}  // namespace uslc
