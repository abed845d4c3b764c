#pragma once
//! NelderMead<Scalar, N>: a fixed-size, allocation-free, noexcept ask/tell Nelder–Mead simplex
//! with box bounds, for the runtime's refinement (one experiment per point, so the optimiser
//! must wait a window between ask() and tell()). Why not NLopt as the offline tuner: NLopt
//! allocates, drives its objective by callback (the offline tuner needs a worker thread to turn
//! that into ask/tell) and does not build for a microcontroller. This is NLopt's NLOPT_LN_NELDERMEAD
//! (nldrmd.c: reflection 1, expansion 2, contraction 1/2, shrink 1/2, points pinned to the bounds
//! as Richardson and Kuester, the same initial simplex, the same x convergence test, dimensions
//! with lo == hi eliminated as NLopt's elimdim) restated as a state machine, so that the runtime
//! and uslc::tune take the same steps on the same costs. Header-only, no exceptions, no RTTI.

#include <cstdint>
#include <limits>

namespace uslc::runtime {

template <class Scalar, int N>
class NelderMead {
  static_assert(N >= 1, "NelderMead needs at least one dimension");

 public:
  enum class State : std::uint8_t {
    idle,       //!< begin() not called, or called with bad arguments
    running,    //!< ask() gives the next point, tell() its cost
    converged,  //!< the simplex is smaller than xtol in every dimension (or collapsed)
    failed      //!< the initial step gives a degenerate simplex (a bound too close)
  };

  //! Starts from x0 inside [lo, hi] with the initial step in every dimension; converged once
  //! every vertex is within xtol of the centroid (the worst vertex excluded), in every dimension
  //! (NLopt's xtol_abs). A dimension with lo == hi stays at x0. The first point asked is x0.
  //! False (state idle) if an argument is not finite, lo > hi, x0 outside, step or xtol <= 0.
  bool begin(const Scalar* x0, const Scalar* lo, const Scalar* hi, Scalar step, Scalar xtol) noexcept {
    state_ = State::idle;
    if (!finite(step) || !(step > 0) || !finite(xtol) || !(xtol > 0)) return false;
    n_ = 0;
    for (int i = 0; i < N; ++i) {
      if (!finite(x0[i]) || !finite(lo[i]) || !finite(hi[i]) || lo[i] > hi[i] || x0[i] < lo[i] ||
          x0[i] > hi[i])
        return false;
      full_[i] = x0[i];
      if (lo[i] < hi[i]) {
        dim_[n_] = i;
        lo_[n_] = lo[i];
        hi_[n_] = hi[i];
        ++n_;
      }
    }
    step_ = step;
    xtol_ = xtol;
    for (int j = 0; j < n_; ++j) v_[0][j] = x0[dim_[j]];
    evaluations_ = 0;
    best_f_ = std::numeric_limits<Scalar>::infinity();
    for (int j = 0; j < n_; ++j) best_[j] = v_[0][j];
    phase_ = Phase::initial;
    index_ = 0;
    set_point(v_[0]);
    state_ = State::running;
    return true;
  }

  State state() const noexcept { return state_; }
  bool running() const noexcept { return state_ == State::running; }
  bool converged() const noexcept { return state_ == State::converged; }

  //! The next point to evaluate (N values; eliminated dimensions at x0). False unless running.
  bool ask(Scalar* x) const noexcept {
    if (state_ != State::running) return false;
    for (int i = 0; i < N; ++i) x[i] = full_[i];
    for (int j = 0; j < n_; ++j) x[dim_[j]] = point_[j];
    return true;
  }

  //! The cost of the point ask() gave (NaN counts as +inf). Ignored unless running.
  void tell(Scalar f) noexcept {
    if (state_ != State::running) return;
    if (f != f) f = std::numeric_limits<Scalar>::infinity();
    ++evaluations_;
    if (f <= best_f_) {  // NLopt's CHECK_EVAL: the last of equal values is kept
      best_f_ = f;
      for (int j = 0; j < n_; ++j) best_[j] = point_[j];
    }
    switch (phase_) {
      case Phase::initial: initial_told(f); return;
      case Phase::reflect: reflect_told(f); return;
      case Phase::expand: expand_told(f); return;
      case Phase::contract: contract_told(f); return;
      case Phase::shrink: shrink_told(f); return;
    }
  }

  //! The lowest cost told and its point (ties: the later one); false before the first tell.
  bool best(Scalar* x, Scalar* f) const noexcept {
    if (evaluations_ == 0) return false;
    for (int i = 0; i < N; ++i) x[i] = full_[i];
    for (int j = 0; j < n_; ++j) x[dim_[j]] = best_[j];
    *f = best_f_;
    return true;
  }
  int evaluations() const noexcept { return evaluations_; }
  int dimensions() const noexcept { return n_; }  //!< not eliminated

  //! The largest distance of a vertex from the centroid of the others (the worst excluded), over
  //! the dimensions: what the convergence test compares with xtol. 0 before the simplex is built.
  Scalar size() const noexcept { return size_; }

 private:
  enum class Phase : std::uint8_t { initial, reflect, expand, contract, shrink };

  static bool finite(Scalar v) noexcept {
    return v == v && v < std::numeric_limits<Scalar>::infinity() &&
           v > -std::numeric_limits<Scalar>::infinity();
  }
  static Scalar abs(Scalar v) noexcept { return v < 0 ? -v : v; }
  //! nldrmd.c's close(): equal to ~450 ulp (1e-13 in double).
  static bool close(Scalar a, Scalar b) noexcept {
    return abs(a - b) <= Scalar(450) * std::numeric_limits<Scalar>::epsilon() * (abs(a) + abs(b));
  }
  //! (f, index) order: nldrmd.c's red-black tree breaks ties by address, i.e. by vertex index.
  bool lower(int a, int b) const noexcept { return f_[a] < f_[b] || (f_[a] == f_[b] && a < b); }

  void set_point(const Scalar* p) noexcept {
    for (int j = 0; j < n_; ++j) point_[j] = p[j];
  }

  //! nldrmd.c's reflectpt: out = c + scale (c - old), pinned to the bounds; false if out
  //! coincides with c or with old.
  bool reflect(Scalar* out, const Scalar* c, Scalar scale, const Scalar* old) const noexcept {
    bool equal_c = true, equal_old = true;
    for (int j = 0; j < n_; ++j) {
      Scalar v = c[j] + scale * (c[j] - old[j]);
      if (v < lo_[j]) v = lo_[j];
      if (v > hi_[j]) v = hi_[j];
      equal_c = equal_c && close(v, c[j]);
      equal_old = equal_old && close(v, old[j]);
      out[j] = v;
    }
    return !(equal_c || equal_old);
  }

  void initial_told(Scalar f) noexcept {
    f_[index_] = f;
    if (index_ == n_) {  // the simplex is complete (n_ == 0: x0 alone)
      if (n_ == 0) {
        state_ = State::converged;
        return;
      }
      iterate();
      return;
    }
    // Vertex index_ + 1: the best point so far (nldrmd.c builds from its running minimiser, not
    // from x0) with dimension index_ moved by the step, nldrmd.c's rules at a bound.
    const int i = index_++;
    Scalar* p = v_[index_];
    for (int j = 0; j < n_; ++j) p[j] = best_[j];
    const Scalar x = best_[i];
    p[i] = x + step_;
    if (p[i] > hi_[i]) p[i] = hi_[i] - x > step_ * Scalar(0.1) ? hi_[i] : x - step_;
    if (p[i] < lo_[i]) {
      if (x - lo_[i] > step_ * Scalar(0.1)) {
        p[i] = lo_[i];
      } else {
        p[i] = x + step_;
        if (p[i] > hi_[i]) p[i] = Scalar(0.5) * ((hi_[i] - x > x - lo_[i] ? hi_[i] : lo_[i]) + x);
      }
    }
    if (close(p[i], x)) {
      state_ = State::failed;
      return;
    }
    set_point(p);
  }

  //! The top of nldrmd.c's loop: order, centroid, convergence test, reflection.
  void iterate() noexcept {
    low_ = 0;
    high_ = 0;
    for (int k = 1; k <= n_; ++k) {
      if (lower(k, low_)) low_ = k;
      if (lower(high_, k)) high_ = k;
    }
    second_ = high_ == 0 ? 1 : 0;
    for (int k = 0; k <= n_; ++k)
      if (k != high_ && lower(second_, k)) second_ = k;
    const Scalar ninv = Scalar(1) / Scalar(n_);  // as nldrmd.c, for the same rounding
    for (int j = 0; j < n_; ++j) {
      Scalar s = 0;
      for (int k = 0; k <= n_; ++k)
        if (k != high_) s += v_[k][j];
      c_[j] = s * ninv;
    }
    bool small = true;
    size_ = 0;
    for (int j = 0; j < n_; ++j) {
      Scalar r = 0;
      for (int k = 0; k <= n_; ++k) {
        const Scalar d = abs(v_[k][j] - c_[j]);
        if (d > r) r = d;
      }
      // NLopt compares (c + r) - c with xtol, as here.
      if (!(abs((c_[j] + r) - c_[j]) < xtol_)) small = false;
      if (r > size_) size_ = r;
    }
    if (small) {
      state_ = State::converged;
      return;
    }
    if (!reflect(trial_, c_, Scalar(1), v_[high_])) {
      state_ = State::converged;
      return;
    }
    phase_ = Phase::reflect;
    set_point(trial_);
  }

  void reflect_told(Scalar fr) noexcept {
    fr_ = fr;
    if (fr < f_[low_]) {  // a new best: try twice as far
      for (int j = 0; j < n_; ++j) reflected_[j] = trial_[j];
      if (!reflect(trial_, c_, Scalar(2), v_[high_])) {
        state_ = State::converged;
        return;
      }
      phase_ = Phase::expand;
      set_point(trial_);
      return;
    }
    if (fr < f_[second_]) {  // better than the second worst: accept
      replace_high(trial_, fr);
      return;
    }
    // A new worst: contract, inside if the reflection is no better than the worst.
    for (int j = 0; j < n_; ++j) reflected_[j] = trial_[j];
    if (!reflect(trial_, c_, f_[high_] <= fr ? Scalar(-0.5) : Scalar(0.5), v_[high_])) {
      state_ = State::converged;
      return;
    }
    phase_ = Phase::contract;
    set_point(trial_);
  }

  void expand_told(Scalar fe) noexcept {
    if (fe >= fr_) replace_high(reflected_, fr_);
    else replace_high(trial_, fe);
  }

  void contract_told(Scalar fc) noexcept {
    if (fc < fr_ && fc < f_[high_]) {
      replace_high(trial_, fc);
      return;
    }
    // Failed contraction: every vertex but the best halfway towards it, in index order.
    index_ = -1;
    next_shrink();
  }

  void next_shrink() noexcept {
    for (++index_; index_ <= n_ && index_ == low_; ++index_) {
    }
    if (index_ > n_) {
      iterate();
      return;
    }
    Scalar* p = v_[index_];
    if (!reflect(p, v_[low_], Scalar(-0.5), p)) {
      state_ = State::converged;
      return;
    }
    phase_ = Phase::shrink;
    set_point(p);
  }

  void shrink_told(Scalar f) noexcept {
    f_[index_] = f;
    next_shrink();
  }

  void replace_high(const Scalar* x, Scalar f) noexcept {
    for (int j = 0; j < n_; ++j) v_[high_][j] = x[j];
    f_[high_] = f;
    iterate();
  }

  State state_ = State::idle;
  Phase phase_ = Phase::initial;
  int n_ = 0;           // dimensions not eliminated
  int dim_[N] = {};     // their indices in the full point
  Scalar full_[N] = {};  // x0: the eliminated dimensions' values
  Scalar lo_[N] = {}, hi_[N] = {};
  Scalar step_ = 1, xtol_ = 1, size_ = 0;
  Scalar v_[N + 1][N] = {};  // the simplex
  Scalar f_[N + 1] = {};
  Scalar c_[N] = {}, trial_[N] = {}, reflected_[N] = {}, point_[N] = {}, best_[N] = {};
  Scalar fr_ = 0, best_f_ = 0;
  int low_ = 0, high_ = 0, second_ = 0, index_ = 0, evaluations_ = 0;
};

}  // namespace uslc::runtime
