#include "uslc/tuning/plan.hpp"

#include <algorithm>
#include <cmath>

#include "uslc/search/log_box.hpp"
#include "uslc/tuning/evaluator.hpp"
#include "uslc/tuning/tuner.hpp"

namespace uslc {

//! One descent: the policy's line search, then a refinement or probes (plan.hpp).
class Descent {
 public:
  Descent(const TunerSettings& s, const PolicySetup& policy)
      : s_(s), policy_(s.policy, policy), probes_(s.probes) {}

  //! Nothing once its refinement has converged.
  std::optional<Proposal> propose(const History& h) {
    switch (stage_) {
      case Stage::policy:
        return policy_.propose(h);
      case Stage::probes:
        return probes_.propose(h);
      case Stage::refine:
        break;
    }
    // From the best when the line search failed (made here: the best is the same).
    if (!refinement_) refinement_ = make_refinement(s_, h.incumbent.best(), 0);
    return refinement_->propose(h);
  }

  void observe(const Trial& trial, bool improved) {
    switch (stage_) {
      case Stage::refine:
        return refinement_->observe(trial, improved);
      case Stage::probes:
        if (probes_.judge(trial, improved)) stage_ = Stage::policy, policy_.start_trial();
        return;
      case Stage::policy:
        break;
    }
    switch (policy_.judge(trial, improved)) {
      case PolicyLineSearch::Outcome::going_on:
        return;
      case PolicyLineSearch::Outcome::improved:
        return probes_.policy_improved();
      case PolicyLineSearch::Outcome::small_step:
        if (s_.refinement != TunerSettings::Refinement::probes) {
          stage_ = Stage::refine;
          return;
        }
        probes_.take_over(false);
        stage_ = Stage::probes;
        return;
      case PolicyLineSearch::Outcome::failed_trial:
        probes_.take_over(true);
        stage_ = Stage::probes;
        return;
    }
  }

  bool stalled() const {
    return stage_ == Stage::policy   ? policy_.stalled()
           : stage_ == Stage::probes ? probes_.stalled()
                                     : false;
  }

 private:
  enum class Stage { policy, probes, refine };
  const TunerSettings& s_;
  PolicyLineSearch policy_;
  CoordinateProbes probes_;
  std::unique_ptr<ProposalStrategy> refinement_;
  Stage stage_ = Stage::policy;
};

TuningPlan::TuningPlan(const TunerSettings& settings, const PidSettings& controller,
                       const ExperimentSettings& experiment, const PolicySetup& policy,
                       Incumbent& incumbent, bool later_descents)
    : s_(settings),
      policy_(policy),
      incumbent_(incumbent),
      model_(settings, controller, experiment),
      stage_(settings.model.proposals > 0 ? Stage::model : Stage::descent),
      descent_(new_descent()),
      descents_on_(later_descents && settings.descents.kd_factor > 0.0 &&
                   settings.descents.kd_factor != 1.0) {}

TuningPlan::~TuningPlan() = default;

std::unique_ptr<Descent> TuningPlan::new_descent() const {
  return std::make_unique<Descent>(s_, policy_);
}

bool TuningPlan::another_descent() const {
  return descents_on_ && !descents_over_ && descents_ < s_.descents.count;
}

std::optional<Proposal> TuningPlan::propose(const History& h) {
  for (;;) {
    switch (stage_) {
      case Stage::model:
        if (auto p = model_.propose(h)) return p;
        stage_ = Stage::descent;
        continue;
      case Stage::descent:
        if (auto p = descent_->propose(h)) return p;
        if (another_descent()) {
          // From this descent's own best: the best so far if it won, else further out (more D
          // again) rather than the same start again from the best so far.
          ++descents_;
          stage_ = Stage::restart;
          start_ = std::make_unique<Restart>(s_.descents);
          return start_->propose(h);
        }
        if (later_) {
          later_ = false, descents_over_ = true;
          incumbent_.return_to_global();  // the restarts go on from the better descent
        }
        restart_ = 0;
        stage_ = Stage::restarts;
        break;
      case Stage::restart:
        return std::nullopt;  // unreachable: observe() starts its descent
      case Stage::restarts:
        if (auto p = refinement_ ? refinement_->propose(h) : std::nullopt) return p;
        break;
    }
    // Converged: again from the best with a bolder step, a few times.
    if (restart_ == s_.nlopt.restarts) return std::nullopt;
    refinement_ = make_refinement(s_, h.incumbent.best(), ++restart_);
  }
}

void TuningPlan::observe(const Trial& trial, bool improved) {
  switch (stage_) {
    case Stage::model:
      return model_.observe(trial, improved);
    case Stage::descent:
      return descent_->observe(trial, improved);
    case Stage::restarts:
      return refinement_->observe(trial, improved);
    case Stage::restart:
      break;
  }
  // A later descent has started (from its own best, accepted unless it is unsafe). An unsafe
  // (or diverged) start ends the later descents: this one goes on from the last one's best. The start counts
  // as the policy's first step of the new descent.
  if (trial.diverged || trial.unsafe) descents_over_ = true;
  later_ = !trial.diverged && !trial.unsafe;
  descent_ = new_descent();
  stage_ = Stage::descent;
  descent_->observe(trial, improved);
}

bool TuningPlan::stalled() const { return stage_ == Stage::descent && descent_->stalled(); }

std::unique_ptr<ProposalStrategy> make_refinement(const TunerSettings& s, const Trial& best,
                                                  int restart) {
  const PidGains& gains = best.gains;
  const double b[3] = {gains.kp, gains.ki, gains.kd};
  const double lo_bound[3] = {s.limits.min.kp, s.limits.min.ki, s.limits.min.kd};
  const double hi_bound[3] = {s.limits.max.kp, s.limits.max.ki, s.limits.max.kd};
  const std::array<double, 3>& x0 = best.sample.x;
  LogBox box{x0, x0};
  for (std::size_t i = 0; i < 3; ++i) {
    if (!(b[i] > 0.0)) continue;  // fixed at 0 in ln space, never used
    const LogInterval<double> interval = log_box_holding(x0[i], lo_bound[i], hi_bound[i]);
    box.lo[i] = interval.lo, box.hi[i] = interval.hi;
  }
  // The residual model serves J only: while the best is too sensitive (ranked by its excess,
  // not by J) and for the restarts, which look for another basin, Nelder–Mead on the merit.
  using R = TunerSettings::Refinement;
  if (s.refinement == R::least_squares && best.merit < kTooSensitive && restart == 0)
    return std::make_unique<ResidualTrustRegion>(s.trust_region, box,
                                                 std::log(s.limits.max_change_factor), best);
  const auto algorithm = s.refinement == R::bobyqa ? AskTellOptimiser::Algorithm::bobyqa
                                                   : AskTellOptimiser::Algorithm::nelder_mead;
  return std::make_unique<NloptLocal>(algorithm, box, s.nlopt.first_step * std::pow(2.0, restart),
                                      s.nlopt.xtol, best);
}

}  // namespace uslc
