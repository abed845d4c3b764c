// uslc dataset: the offline training data of eq. (2) - sampled plants, the expert's K* and
// target, and rows around K* - written as one CSV (see docs/TRAINING.md).

#include <fmt/format.h>
#include <unistd.h>

#include <algorithm>
#include <charconv>
#include <chrono>
#include <cstdlib>
#include <iostream>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>

#ifdef USLC_WITH_MPI
#include <mpi.h>
#endif

#include "commands.hpp"
#include "uslc/report/files.hpp"
#include "uslc/training/dataset.hpp"

namespace uslc::cli {
namespace {

struct DatasetCliOptions {
  long long plants = 0;
  std::uint64_t seed = 1;
  std::string out;
  std::string shard;
  long long rows_per_plant = 50;
  long long augment = 1;
  int threads = 0;
  double bias = 0.2;
  std::string expert_log;
  bool quiet = false;
  bool json = false;
};

long long parse_count(const std::string& text, const std::string& what) {
  long long v = 0;
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), v);
  if (text.empty() || ec != std::errc() || end != text.data() + text.size())
    throw UsageError("--shard: '" + text + "' is not an integer (" + what + ")");
  return v;
}

//! "I/N" -> (I, N); throws UsageError.
std::pair<std::size_t, std::size_t> parse_shard(const std::string& text) {
  const std::size_t slash = text.find('/');
  if (slash == std::string::npos) throw UsageError("--shard: expected I/N, got '" + text + "'");
  const long long index = parse_count(text.substr(0, slash), "shard index");
  const long long count = parse_count(text.substr(slash + 1), "shard count");
  if (count < 1) throw UsageError("--shard: the shard count must be >= 1, got '" + text + "'");
  if (index < 0 || index >= count)
    throw UsageError("--shard: the index must be in [0, " + std::to_string(count) + "), got '" +
                     text + "'");
  return {static_cast<std::size_t>(index), static_cast<std::size_t>(count)};
}

//! A one-line progress bar redrawn in place on a terminal.
class ProgressBar {
 public:
  explicit ProgressBar(bool enabled) : enabled_(enabled) {}
  void update(std::size_t done, std::size_t total) {
    if (!enabled_ || total == 0) return;
    constexpr int kWidth = 40;
    const int filled = static_cast<int>(kWidth * done / total);
    std::cerr << fmt::format("\rdataset [{}{}] {}/{} plants", std::string(filled, '#'),
                             std::string(kWidth - filled, ' '), done, total)
              << std::flush;
    if (done == total) std::cerr << "\n";
  }

 private:
  bool enabled_;
};


#ifdef USLC_WITH_MPI
//! MPI for the time of one command, only when launched by mpirun (OpenMPI, MPICH or PMIx
//! environment): a plain `uslc dataset` never initialises MPI.
class MpiSession {
 public:
  MpiSession() {
    const bool launched = std::getenv("OMPI_COMM_WORLD_SIZE") || std::getenv("PMI_SIZE") ||
                          std::getenv("PMIX_RANK");
    if (!launched) return;
    MPI_Init(nullptr, nullptr);
    active_ = true;
    MPI_Comm_rank(MPI_COMM_WORLD, &rank_);
    MPI_Comm_size(MPI_COMM_WORLD, &size_);
  }
  ~MpiSession() {
    if (active_) MPI_Finalize();
  }
  MpiSession(const MpiSession&) = delete;
  MpiSession& operator=(const MpiSession&) = delete;
  int rank() const { return rank_; }
  int size() const { return size_; }

 private:
  bool active_ = false;
  int rank_ = 0;
  int size_ = 1;
};

constexpr std::size_t kMpiChunk = std::size_t{1} << 30;  // MPI counts are int

//! Every rank's text to rank 0, in rank order (rank 0's own first); "" on the other ranks.
std::string gather_text(const std::string& mine, int rank, int size) {
  if (rank != 0) {
    unsigned long long n = mine.size();
    MPI_Send(&n, 1, MPI_UNSIGNED_LONG_LONG, 0, 0, MPI_COMM_WORLD);
    for (std::size_t at = 0; at < mine.size(); at += kMpiChunk) {
      const int count = static_cast<int>(std::min(kMpiChunk, mine.size() - at));
      MPI_Send(mine.data() + at, count, MPI_CHAR, 0, 1, MPI_COMM_WORLD);
    }
    return {};
  }
  std::string all = mine;
  for (int r = 1; r < size; ++r) {
    unsigned long long n = 0;
    MPI_Recv(&n, 1, MPI_UNSIGNED_LONG_LONG, r, 0, MPI_COMM_WORLD, MPI_STATUS_IGNORE);
    const std::size_t start = all.size();
    all.resize(start + n);
    for (std::size_t at = 0; at < n; at += kMpiChunk) {
      const int count = static_cast<int>(std::min<std::size_t>(kMpiChunk, n - at));
      MPI_Recv(all.data() + start + at, count, MPI_CHAR, r, 1, MPI_COMM_WORLD, MPI_STATUS_IGNORE);
    }
  }
  return all;
}

//! True on every rank if every rank succeeded; the first failure's message goes to rank 0.
bool all_ok(const std::string& error, int rank, int size, std::string& first_error) {
  const int ok = error.empty() ? 1 : 0;
  std::vector<int> oks(static_cast<std::size_t>(size), 1);
  MPI_Allgather(&ok, 1, MPI_INT, oks.data(), 1, MPI_INT, MPI_COMM_WORLD);
  int failed = -1;
  for (int r = 0; r < size && failed < 0; ++r)
    if (!oks[static_cast<std::size_t>(r)]) failed = r;
  if (failed < 0) return true;
  if (failed != 0) {
    const std::string message = gather_text(rank == failed ? error : std::string(), rank, size);
    if (rank == 0) first_error = "rank " + std::to_string(failed) + ": " + message;
  } else if (rank == 0) {
    first_error = error;
  }
  return false;
}
#endif

int run_dataset(const DatasetCliOptions& opt) {
  if (opt.plants < 1) throw UsageError("--plants must be >= 1, got " + std::to_string(opt.plants));
  if (opt.rows_per_plant < 1)
    throw UsageError("--rows-per-plant must be >= 1, got " + std::to_string(opt.rows_per_plant));
  if (opt.augment < 0) throw UsageError("--augment must be >= 0, got " + std::to_string(opt.augment));
  if (opt.threads < 0) throw UsageError("--threads must be >= 0, got " + std::to_string(opt.threads));
  if (!(opt.bias >= 0.0 && opt.bias < 1.0))
    throw UsageError("--bias must be in [0, 1), got " + std::to_string(opt.bias));
  if (opt.out.empty()) throw UsageError("--out: an output file is required");
  refuse_overlapping_files({{"--out", opt.out}, {"--expert-log", opt.expert_log}}, {});
  check_output_file(opt.out, "--out");
  if (!opt.expert_log.empty()) check_output_file(opt.expert_log, "--expert-log");

  DatasetOptions options;
  options.seed = opt.seed;
  options.plants = static_cast<std::size_t>(opt.plants);
  options.rows_per_plant = static_cast<std::size_t>(opt.rows_per_plant);
  options.augmented_copies = static_cast<std::size_t>(opt.augment);
  options.threads = opt.threads;
  options.families.relative_bias = opt.bias;
  options.expert.keep_history = !opt.expert_log.empty();
  options.validate();
  auto [index, count] = opt.shard.empty() ? std::pair<std::size_t, std::size_t>{0, 1}
                                          : parse_shard(opt.shard);
  int rank = 0, ranks = 1;
#ifdef USLC_WITH_MPI
  const MpiSession mpi;
  rank = mpi.rank();
  ranks = mpi.size();
  if (ranks > 1) {
    if (!opt.shard.empty()) throw UsageError("--shard cannot be combined with mpirun -n > 1");
    index = static_cast<std::size_t>(rank);  // rank r makes shard r/K, rank 0 writes the file
    count = static_cast<std::size_t>(ranks);
  }
#endif
  const ShardRange range = shard_range(options.plants, index, count);

  ProgressBar bar(rank == 0 && !opt.quiet && ::isatty(STDERR_FILENO));
  const auto start = std::chrono::steady_clock::now();
  std::string body, log, error;
  std::size_t rows = 0;
  try {
    const std::vector<PlantRows> plants =
        generate_dataset(options, range, [&](std::size_t done, std::size_t total) {
          bar.update(done, total);
        });
    for (const PlantRows& p : plants) {
      append_dataset_csv(p, body);
      rows += p.rows.size();
      if (!opt.expert_log.empty()) append_expert_history_csv(p, log);
    }
  } catch (const std::exception& e) {
    if (ranks == 1) throw;
    error = e.what();
  }
  ShardRange written = range;
#ifdef USLC_WITH_MPI
  if (ranks > 1) {
    std::string first_error;
    if (!all_ok(error, rank, ranks, first_error)) {
      if (rank == 0) throw std::runtime_error(first_error);
      return 2;
    }
    body = gather_text(body, rank, ranks);
    if (!opt.expert_log.empty()) log = gather_text(log, rank, ranks);
    unsigned long long mine = rows, total = 0;
    MPI_Reduce(&mine, &total, 1, MPI_UNSIGNED_LONG_LONG, MPI_SUM, 0, MPI_COMM_WORLD);
    if (rank != 0) return 0;
    rows = static_cast<std::size_t>(total);
    written = {0, options.plants};
  }
#endif
  write_file_atomically(opt.out, dataset_csv_header() + body);
  if (!opt.expert_log.empty()) write_file_atomically(opt.expert_log, expert_history_csv_header() + log);
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (opt.json) {
    const nlohmann::json j = {{"file", opt.out},
                              {"rows", rows},
                              {"plants", written.last - written.first},
                              {"first_plant", written.first},
                              {"last_plant", written.last},
                              {"mpi_ranks", ranks},
                              {"seconds", seconds},
                              {"rows_per_second", rows / std::max(seconds, 1e-9)}};
    std::cout << j.dump(2) << "\n";
  } else {
    std::cout << fmt::format("wrote {} rows from plants [{}, {}) of {} to {} in {:.3g} s ({:.0f} rows/s)\n",
                             rows, written.first, written.last, options.plants, opt.out, seconds,
                             rows / std::max(seconds, 1e-9));
  }
  return 0;
}

}  // namespace

Action add_dataset_command(CLI::App& app) {
  auto opt = std::make_shared<DatasetCliOptions>();
  CLI::App* cmd = app.add_subcommand("dataset", "Generate the offline training dataset (eq. 2 rows)");
  cmd->add_option("--plants", opt->plants, "Plants in the whole dataset")->required();
  cmd->add_option("--seed", opt->seed, "Seed of the run (plant i uses a stream derived from it)");
  cmd->add_option("--out", opt->out, "CSV file to write")->required();
  cmd->add_option("--shard", opt->shard,
                  "I/N: only the I-th of N contiguous blocks of plants (0-based); the shards' files "
                  "in order, each after the first without its header line, make the whole file");
  cmd->add_option("--rows-per-plant", opt->rows_per_plant, "Simulated rows per plant (default 50)");
  cmd->add_option("--augment", opt->augment, "Augmented copies per simulated row (default 1)");
  cmd->add_option("--threads", opt->threads, "Worker threads (0: all hardware threads)");
  cmd->add_option("--bias", opt->bias, "Relative model bias of every plant (default 0.2)");
  cmd->add_option("--expert-log", opt->expert_log, "Also write every expert evaluation to FILE");
  cmd->add_flag("--quiet", opt->quiet, "No progress bar");
  cmd->add_flag("--json", opt->json, "Print the summary as one JSON object");
#ifdef USLC_WITH_MPI
  cmd->footer("Built with MPI: under mpirun -n K, rank r makes shard r/K and rank 0 gathers the "
              "rows and writes the file (the same bytes as without mpirun).");
#endif
  return [opt] { return run_dataset(*opt); };
}

}  // namespace uslc::cli
