#pragma once
//! An NLopt local optimiser (BOBYQA or Nelder-Mead) driven one experiment at a time (ask/tell). NLopt calls its objective itself;
//! the tuner instead runs one experiment per cycle and must log, limit and stop between them.
//! So the optimiser runs on a worker thread whose objective hands each point to the tuner and
//! waits for its cost: the two threads strictly alternate, so the run stays deterministic.

#include <array>
#include <condition_variable>
#include <mutex>
#include <thread>

namespace uslc {

class AskTellOptimiser {
 public:
  enum class Algorithm { bobyqa, nelder_mead };
  //! Minimises from x0 inside [lo, hi] (lo[i] == hi[i] fixes coordinate i), first trust radius
  //! step, converged when every vertex is within xtol of the centroid in each coordinate.
  AskTellOptimiser(Algorithm algorithm, const std::array<double, 3>& x0,
                   const std::array<double, 3>& lo, const std::array<double, 3>& hi, double step,
                   double xtol);
  //! Stops the optimiser (if still running) and joins its thread.
  ~AskTellOptimiser();
  AskTellOptimiser(const AskTellOptimiser&) = delete;
  AskTellOptimiser& operator=(const AskTellOptimiser&) = delete;

  //! The next point to evaluate; false once the optimiser has converged or failed.
  bool ask(std::array<double, 3>& x);
  //! The cost of the point of the last ask.
  void tell(double cost);

 private:
  enum class State { computing, asking, told, stopping, done };
  static double objective(unsigned n, const double* x, double* grad, void* self);
  void run(Algorithm algorithm, std::array<double, 3> x0, std::array<double, 3> lo, std::array<double, 3> hi,
           double step, double xtol);

  std::mutex mutex_;
  std::condition_variable changed_;
  State state_ = State::computing;
  std::array<double, 3> point_{};
  double cost_ = 0.0;
  void* optimiser_ = nullptr;  //!< the nlopt_opt, set before the first objective call
  std::thread worker_;
};

}  // namespace uslc
