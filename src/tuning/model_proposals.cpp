#include "uslc/tuning/model_proposals.hpp"

#include <cmath>
#include <vector>

#include "uslc/tuning/model_proposal.hpp"
#include "uslc/tuning/tuner.hpp"

namespace uslc {
namespace {

struct ModelMove {
  PidGains gains;
  IdentifiedModel fit;
  double predicted_cost;  // J on the model
};

//! The gains a model of the episode's responses proposes, searched around centre; nullopt if
//! there are none (no usable response, no fit, no robust point on the model).
std::optional<ModelMove> propose_on_fit(const TunerSettings& s, const PidSettings& controller,
                                        const ExperimentSettings& es,
                                        std::span<const StepResponse> episode,
                                        const PidGains& centre,
                                        const std::optional<MeasuredResiduals>& measured,
                                        const std::optional<PidGains>& warm_start,
                                        const std::optional<IdentifiedModel>& last_fit) {
  std::vector<const StepResponse*> responses;
  for (const StepResponse& r : episode) responses.push_back(&r);
  IdentificationOptions io;
  // The plant's time scale is unknown: the window's fifteenth (the rule of the cases) only
  // scales the fit's grid, which spans more than two decades each way.
  io.time_scale = (es.duration - es.t0) / 15.0;
  io.held_input = es.mode == ControllerMode::discrete;
  if (last_fit) io.warm_start = &*last_fit;
  const std::optional<IdentifiedModel> fit = identify_model(responses, io);
  if (!fit) return std::nullopt;
  const double ms_limit = s.model.ms_margin * (s.max_sensitivity > 0.0 ? s.max_sensitivity : 2.0);
  const std::optional<ModelProposal> p =
      propose_from_model(fit->model, controller, es, s, centre, ms_limit, io.time_scale,
                         // The correction is local: for the proposals that follow the first.
                         warm_start ? measured : std::nullopt, warm_start);
  if (!p) return std::nullopt;
  return ModelMove{p->gains, *fit, p->predicted_cost};
}

}  // namespace

bool gains_differ(const PidGains& a, const PidGains& b, double tolerance) {
  const auto differ = [&](double x, double y) {
    return x != y && !(x > 0.0 && y > 0.0 && std::abs(std::log(x / y)) <= tolerance);
  };
  return differ(a.kp, b.kp) || differ(a.ki, b.ki) || differ(a.kd, b.kd);
}

std::optional<Proposal> ModelProposals::propose(const History& h) {
  if (!active_ || made_ >= s_.model.proposals) return std::nullopt;
  const Trial& best = h.incumbent.best();
  // A proposal goes on from the last one while the change limit held it short.
  const bool on_the_way = last_ && clipped_;
  const PidGains base = on_the_way ? h.latest.gains : best.gains;
  // Where the model's error is measured: the latest experiment (where the model was last
  // tried, accepted or not), else the best, if its response reached both times.
  std::optional<MeasuredResiduals> measured;
  if (h.latest.sample.smooth)
    measured = MeasuredResiduals{h.latest.gains, h.latest.sample.r};
  else if (best.sample.smooth)
    measured = MeasuredResiduals{best.gains, best.sample.r};
  const std::optional<ModelMove> m =
      propose_on_fit(s_, controller_, experiment_, h.responses, base, measured, target_, fit_);
  // One that would not move the gains ends the proposals: the model has nothing to add; so
  // does one after a rejected target (not a step on the way) that would run it again.
  last_ = active_ =
      m && gains_differ(base, m->gains, 1e-3) &&
      !(!h.latest_accepted && !on_the_way && target_ && !gains_differ(*target_, m->gains, 1e-3));
  if (!last_) return std::nullopt;
  target_ = m->gains;
  fit_ = m->fit;
  ++made_;
  return Proposal{m->gains,        base, Move::model, 0.0, Refiner::none, m->fit.model.to_string(),
                  m->predicted_cost};
}

void ModelProposals::observe(const Trial& trial, bool improved) {
  clipped_ = gains_differ(trial.gains, *target_, 1e-9);
  if (improved) {
    rejections_ = 0;
    return;
  }
  // Its response was near where the model was wrong: fitted again with it, the model gets
  // another try; the third rejected target in a row ends the proposals. A clipped one is a
  // step on the way.
  if (!clipped_) ++rejections_;
  // Refused by the safety filter, it brought no new response: fitted again, the model would
  // propose the same.
  active_ = !trial.diverged && !trial.too_sensitive && !trial.refused && rejections_ <= 2;
}

}  // namespace uslc
