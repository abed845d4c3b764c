#include "uslc/report/tuning_report.hpp"

#include <cmath>
#include <cstdio>
#include <limits>
#include <sstream>
#include <stdexcept>

#include "uslc/experiment/batch.hpp"
#include "uslc/report/files.hpp"
#include "uslc/report/gnuplot.hpp"
#include "uslc/report/html.hpp"
#include "uslc/report/json.hpp"

namespace uslc {
namespace {

namespace fs = std::filesystem;

std::string number(double v) {
  if (!std::isfinite(v)) return "nan";
  char b[32];
  std::snprintf(b, sizeof b, "%.10g", v);
  return b;
}

std::string number(const std::optional<double>& v) { return v ? number(*v) : "nan"; }

nlohmann::json side(const PidGains& g, double cost, const StepEvaluation& e) {
  return {{"gains", to_json(g)}, {"cost", cost}, {"indicators", to_json(e)}};
}

//! Draws NAME.svg in the report folder: gnuplot runs there and reads the script on stdin, so no
//! path is written into the script and nothing goes through a shell.
void plot(const fs::path& folder, const std::string& name, const std::string& body) {
  const std::string script =
      "set terminal svg size 900,560 dynamic enhanced font 'sans,13' background rgb 'white'\n"
      "set output " + gnuplot_string(name + ".svg") + "\n"
      "set datafile separator ','\nset datafile missing 'nan'\nset grid\nset key outside right\n" + body;
  run_gnuplot(folder, script, "report: the figure " + name + ".svg");
}

//! "set title '<case>: <what>' noenhanced": the case's name is plain text, whatever it holds.
std::string title_line(const std::string& title, const std::string& what) {
  return "set title " + gnuplot_string(title + ": " + what) + " noenhanced\n";
}

std::string surface_csv(const TuningResult& result, const ReportOptions& o, double& kp_lo,
                        double& kp_hi, double& kd_lo, double& kd_hi) {
  // A log grid around the gains the run visited, at the best Ki.
  kp_lo = kp_hi = result.best_gains.kp;
  kd_lo = kd_hi = result.best_gains.kd;
  for (const auto& c : result.history) {
    kp_lo = std::min(kp_lo, c.gains.kp), kp_hi = std::max(kp_hi, c.gains.kp);
    kd_lo = std::min(kd_lo, c.gains.kd), kd_hi = std::max(kd_hi, c.gains.kd);
  }
  kp_lo = std::max(kp_lo / 2, 1e-6), kp_hi *= 2, kd_lo = std::max(kd_lo / 2, 1e-6), kd_hi *= 2;
  const int n = o.surface_points;
  std::vector<ExperimentJob> jobs;
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) {
      PidSettings pid = o.controller;
      pid.gains = result.best_gains;
      pid.gains.kp = kp_lo * std::pow(kp_hi / kp_lo, i / double(n - 1));
      pid.gains.kd = kd_lo * std::pow(kd_hi / kd_lo, j / double(n - 1));
      ExperimentSettings s = o.experiment;
      s.noise_std = 0.0;
      jobs.push_back({*o.model, pid, s});
    }
  const auto responses = run_batch(jobs);
  std::string out;
  for (std::size_t k = 0; k < jobs.size(); ++k) {
    const auto& r = responses[k];
    EvaluationOptions eo;
    const StepEvaluation e =
        evaluate_response(r.sampled(), eo);
    const double cost = tuning_cost(e, o.tuner, r.duration - r.t0, r.amplitude);
    out += number(jobs[k].pid.gains.kp) + "," + number(jobs[k].pid.gains.kd) + "," +
           number(std::log10(cost)) + "\n";
    if ((k + 1) % static_cast<std::size_t>(n) == 0) out += "\n";  // gnuplot grid rows
  }
  return out;
}

//! Ms from the verified response (NaN when not estimated).
SensitivityEstimate ms_estimate(const Verification& v) {
  if (v.evaluation.sensitivity) return *v.evaluation.sensitivity;
  SensitivityEstimate none;
  none.peak = std::numeric_limits<double>::quiet_NaN();
  return none;
}

//! Ms from the verified response, and the margins on the model identified from it.
std::string robustness_html(const Verification& v) {
  const SensitivityEstimate ms = ms_estimate(v);
  std::string out = "<p>Ms estimated from the verified response: " +
                    (std::isfinite(ms.peak) ? number(ms.peak) : std::string("none"));
  if (v.evaluation.sensitivity && !ms.reliable)
    out += " (" + std::string(to_string(ms.issue)) + ": not reliable)";
  if (!v.margins) return out + ". No model identified: " + html_escape(v.margins_why_none) + ".</p>";
  const LoopMargins& m = *v.margins;
  // A margin without a crossing is infinite.
  const auto margin = [](double x) { return std::isinf(x) ? std::string("infinite") : number(x); };
  return out + ". On the model identified from it, " + html_escape(v.identified_model) + ": " +
         (m.stable ? "gain margin " + margin(m.gain_margin) + " (" +
                         margin(to_decibels(m.gain_margin)) + " dB), phase margin " +
                         margin(m.phase_margin) + " deg, Ms " + number(m.ms)
                   : std::string("the closed loop is unstable")) +
         ".</p>";
}

//! The verified indicators, or why the result is not verified.
std::string verification_html(const Verification& v) {
  if (!v.ran) return "<p>Not verified: the verification was off.</p>";
  if (v.experiments == 0) return "<p><b>Not verified</b>: " + html_escape(v.reason) + ".</p>";
  const StandardStepInfo& s = v.evaluation.standard;
  std::string out = std::string("<p>") + (v.verified ? "Verified" : "<b>Not verified</b>") +
                    " on a " + number(v.window) + " s window (Kp " + number(v.gains.kp) + ", Ki " +
                    number(v.gains.ki) + ", Kd " + number(v.gains.kd) + "): overshoot " +
                    number(s.overshoot) + " %, rise " + number(s.rise_time) + " s, 2 % settling " +
                    number(s.settling_time) + " s, peak |u| " + number(v.peak_abs_u) +
                    (v.target_met ? "; the target is met" : "; the target is not met");
  if (!v.reason.empty()) out += ". " + html_escape(v.reason);
  return out + ".</p>" + robustness_html(v);
}

//! The safety filter on a cycle's next candidate: null when it let the proposal run as it was.
nlohmann::json filtered_json(const CycleRecord& c) {
  if (c.filtered.passed && c.filter_refusals == 0) return nullptr;
  const auto finite = [](double x) { return std::isfinite(x) ? nlohmann::json(x) : nlohmann::json(); };
  return {{"constraint", c.filtered.constraint}, {"predicted", finite(c.filtered.predicted)},
          {"bound", finite(c.filtered.bound)},   {"model", c.filtered.model},
          {"reason", c.filtered.text()},         {"refused", c.filter_refusals},
          {"fraction", c.filter_fraction},      {"adjustment", c.filter_adjustment}};
}

}  // namespace

nlohmann::json cycle_json(const CycleRecord& c, bool replayed) {
  return {{"cycle", c.cycle},
          {"phase", to_string(c.phase)},
          {"gains", to_json(c.gains)},
          {"cost", c.cost},
          {"cost_std", c.cost_std},
          {"best_cost", c.best_cost},
          {"accepted", c.accepted},
          {"diverged", c.diverged},
          {"unsafe", c.unsafe},
          {"aborted", c.aborted},
          {"unsafe_reason", c.unsafe_reason},
          {"too_sensitive", c.too_sensitive},
          {"over_overshoot_limit", c.over_overshoot_limit},
          {"predicted", c.predicted},
          {"step", c.step},
          {"move", to_string(c.move)},
          {"refiner", to_string(c.refiner)},
          {"identified_model", c.identified_model},
          {"next", to_json(c.next)},
          {"window", c.window},
          {"window_grown", c.window_grown},
          {"filtered", filtered_json(c)},
          {"replayed", replayed},
          {"indicators", to_json(c.evaluation)}};
}

namespace {

//! A bound for JSON: an infinite one is none (null).
nlohmann::json bound(double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(); }

nlohmann::json safety_json(const SafetyLimits& l) {
  return {{"max_overshoot", l.max_overshoot}, {"y_min", bound(l.y_min)},
          {"y_max", bound(l.y_max)},         {"max_abs_u", bound(l.max_abs_u)},
          {"persistence", l.persistence}};
}

nlohmann::json verification_json(const Verification& v) {
  const StandardStepInfo& s = v.evaluation.standard;
  const SensitivityEstimate ms = ms_estimate(v);
  const auto finite = [](double x) { return std::isfinite(x) ? nlohmann::json(x) : nlohmann::json(); };
  return {{"ran", v.ran},
          {"verified", v.verified},
          {"reason", v.reason},
          {"gains", to_json(v.gains)},
          {"window", v.window},
          {"overshoot", finite(s.overshoot)},
          {"rise_time", finite(s.rise_time)},
          {"settling_time", finite(s.settling_time)},
          {"peak_abs_u", finite(v.peak_abs_u)},
          {"target_met", v.target_met},
          {"experiments", v.experiments},
          {"ms_estimate", finite(ms.peak)},
          {"ms_estimate_issue", ms.reliable || !v.evaluation.sensitivity ? "" : to_string(ms.issue)},
          {"margins", v.margins ? to_json(*v.margins) : nlohmann::json()},
          {"identified_model", v.identified_model},
          {"margins_why_none", v.margins_why_none}};
}

}  // namespace

nlohmann::json tuning_json(const TuningResult& r, int replayed_cycles) {
  nlohmann::json history = nlohmann::json::array();
  for (const auto& c : r.history)
    history.push_back(cycle_json(c, static_cast<int>(history.size()) < replayed_cycles));
  return {{"converged", r.converged},
          {"stop_reason", stop_text(r)},
          {"cycles", r.cycles},
          {"experiments", r.experiments},
          {"initial", side(r.initial_gains, r.initial_cost, r.initial)},
          {"best", side(r.best_gains, r.best_cost, r.best)},
          {"max_overshoot_during_learning", r.max_overshoot_during_learning},
          {"relearn_events", r.relearn_events},
          {"window", r.window},
          {"window_growths", r.window_growths},
          {"accomplished", accomplished(r)},
          {"verified", r.verification.verified},
          {"verification", verification_json(r.verification)},
          {"unsafe", r.unsafe_experiments},
          {"aborted", r.aborted_experiments},
          {"filtered", r.filtered_candidates},
          {"refused", r.refused_proposals},
          {"filter_predictions", r.filter_predictions},
          {"safety", safety_json(r.safety)},
          {"history", history}};
}

std::string cycles_csv(const TuningResult& r) {
  std::string out =
      "cycle,phase,kp,ki,kd,cost,best_cost,accepted,diverged,overshoot,rise_time,settling_time,"
      "paper_overshoot,paper_error,paper_rise_time,paper_settling_time,d1,d2,d3,step,move,refiner\n";
  for (const auto& c : r.history) {
    const auto& s = c.evaluation.standard;
    const auto& p = c.evaluation.paper;
    out += std::to_string(c.cycle) + "," + std::string(to_string(c.phase)) + "," + number(c.gains.kp) + "," +
           number(c.gains.ki) + "," + number(c.gains.kd) + "," + number(c.cost) + "," +
           number(c.best_cost) + "," + (c.accepted ? "1" : "0") + "," + (c.diverged ? "1" : "0") +
           "," + number(s.overshoot) + "," + number(s.rise_time) + "," + number(s.settling_time) +
           "," + number(p.overshoot) + "," + number(p.error) + "," + number(p.rise_time) + "," +
           number(p.settling_time) + "," + number(c.predicted[0]) + "," + number(c.predicted[1]) +
           "," + number(c.predicted[2]) + "," + number(c.step) + "," + std::string(to_string(c.move)) + "," + std::string(to_string(c.refiner)) +
           "\n";
  }
  return out;
}

std::string responses_csv(const TuningResult& r) {
  std::string out = "experiment,t,r,y,u\n";
  for (std::size_t k = 0; k < r.responses.size(); ++k) {
    const auto& x = r.responses[k];
    const std::string prefix = std::to_string(k) + ",";
    for (std::size_t i = 0; i < x.t.size(); ++i)
      out += prefix + number(x.t[i]) + "," + number(x.r[i]) + "," + number(x.y[i]) + "," +
             number(x.u[i]) + "\n";
  }
  return out;
}

namespace {

//! y(t) of every experiment (grey), the initial (blue) and learned (red) ones named, the
//! setpoint and its 2 % band; u(t) of the initial and learned loops beneath.
std::string responses_figure(const TuningResult& result, std::size_t best_index, const std::string& title) {
  const auto file = [](std::size_t k) { return gnuplot_string("responses/experiment-" + std::to_string(k) + ".csv"); };
  const double r = result.responses.front().amplitude;
  double t_end = 0.0;
  for (const auto& x : result.responses)
    if (!x.t.empty() && std::isfinite(x.t.back())) t_end = std::max(t_end, x.t.back());
  // One time axis for both: the same range and margins.
  std::string y = "set multiplot layout 2,1\nset lmargin at screen 0.1\nset rmargin at screen 0.76\n" +
                  (t_end > 0.0 ? "set xrange [0:" + number(t_end) + "]\n" : std::string()) +
                  title_line(title, "step responses while learning") +
                  "set ylabel 'y'\nset format x ''\nset key outside right\n"
                  "set object 1 rect from graph 0, first " + number(r * 0.98) + " to graph 1, first " +
                  number(r * 1.02) + " fc rgb '#e8f3e8' fs solid 1.0 noborder behind\nplot ";
  for (std::size_t k = 0; k < result.responses.size(); ++k)
    y += file(k) + " using 1:3 with lines lw 1 lc rgb '#c7d3df' " + (k == 0 ? "title 'experiments'" : "notitle") + ", ";
  y += file(0) + " using 1:2 with lines lw 1.5 dt 2 lc rgb 'black' title 'setpoint', " +
       "1/0 with filledcurves lc rgb '#e8f3e8' title '2 % band', " +
       file(0) + " using 1:3 with lines lw 3 lc rgb '#1f77b4' title 'initial', " + file(best_index) +
       " using 1:3 with lines lw 4 lc rgb '#d62728' title 'learned'\n";
  y += "unset title\nunset object 1\nset format x '%g'\nset xlabel 't [s]'\nset ylabel 'u'\nplot " +
       file(0) + " using 1:4 with lines lw 2 lc rgb '#1f77b4' title 'initial', " + file(best_index) +
       " using 1:4 with lines lw 3 lc rgb '#d62728' title 'learned'\nunset multiplot\n";
  return y;
}

}  // namespace

void write_tuning_report(const fs::path& dir, const TuningResult& result, const ReportOptions& o) {
  StagedFolder folder(dir, "report", {"report.json"});
  write_tuning_report_files(folder.path(), result, o);
  folder.commit();
}

void write_tuning_report_files(const fs::path& dir, const TuningResult& result, const ReportOptions& o) {
  std::error_code ec;
  write_file_atomically(dir / "cycles.csv", cycles_csv(result));
  write_file_atomically(dir / "responses.csv", responses_csv(result));
  write_file_atomically(dir / "report.json", tuning_json(result, o.replayed_cycles).dump(2) + "\n");

  // Per-experiment response files (t, r, y, u) keep the gnuplot scripts simple.
  std::size_t best_index = 0;
  for (std::size_t k = 0; k < result.history.size(); ++k)
    if (result.history[k].accepted && result.history[k].phase != Phase::monitor) best_index = k;
  const fs::path resp_dir = dir / "responses";
  fs::create_directories(resp_dir, ec);
  if (ec) throw std::runtime_error("report: cannot create " + resp_dir.string() + ": " + ec.message());
  for (std::size_t k = 0; k < result.responses.size(); ++k) {
    const auto& x = result.responses[k];
    std::string csv;
    for (std::size_t i = 0; i < x.t.size(); ++i)
      csv += number(x.t[i]) + "," + number(x.r[i]) + "," + number(x.y[i]) + "," + number(x.u[i]) + "\n";
    write_file_atomically(dir / ("responses/experiment-" + std::to_string(k) + ".csv"), csv);
  }
  if (!result.responses.empty()) plot(dir, "responses", responses_figure(result, best_index, o.title));

  const std::string cycles = gnuplot_string("cycles.csv");
  plot(dir, "cost",
       title_line(o.title, "cost per cycle") + "set xlabel 'cycle'\nset ylabel 'J'\n"
       "set logscale y\nplot " + cycles + " skip 1 using 1:6 with linespoints pt 7 ps 0.6 title 'J of the experiment', "
       "'' skip 1 using 1:7 with lines lw 3 title 'best J'\n");
  plot(dir, "delta",
       title_line(o.title, "predicted update per cycle") + "set xlabel 'cycle'\nset ylabel 'policy output'\n"
       "plot " + cycles + " skip 1 using 1:17 with linespoints pt 7 ps 0.5 title 'dK1 (Kp)', "
       "'' skip 1 using 1:18 with linespoints pt 7 ps 0.5 title 'dK2 (Ki)', "
       "'' skip 1 using 1:19 with linespoints pt 7 ps 0.5 title 'dK3 (Kd)'\n");
  plot(dir, "gains",
       title_line(o.title, "gains per cycle") + "set xlabel 'cycle'\nset ylabel 'gain'\nset logscale y\n"
       "plot " + cycles + " skip 1 using 1:3 with linespoints pt 7 ps 0.5 title 'Kp', "
       "'' skip 1 using 1:4 with linespoints pt 7 ps 0.5 title 'Ki', "
       "'' skip 1 using 1:5 with linespoints pt 7 ps 0.5 title 'Kd'\n");

  const bool surface = o.cost_surface && o.model.has_value() && o.surface_points >= 3;
  if (surface) {
    double kp_lo, kp_hi, kd_lo, kd_hi;
    write_file_atomically(dir / "surface.csv", surface_csv(result, o, kp_lo, kp_hi, kd_lo, kd_hi));
    std::string path;
    for (const auto& c : result.history)
      if (c.phase != Phase::monitor) path += number(c.gains.kp) + "," + number(c.gains.kd) + "\n";
    write_file_atomically(dir / "path.csv", path);
    plot(dir, "surface",
         title_line(o.title, "log10 J over (Kp, Kd) at the learned Ki, with the learning path") +
         "set xlabel 'Kp'\nset ylabel 'Kd'\nset logscale xy\nset view map\nset pm3d map interpolate 0,0\n"
         "set palette rgbformulae 33,13,10\nset cblabel 'log10 J'\nset key below\n"
         "splot 'surface.csv' using 1:2:3 with pm3d notitle, "
         "'path.csv' using 1:2:(0) with linespoints lw 2 pt 7 lc rgb 'black' title 'learning path'\n");
  }

  std::ostringstream html;
  const auto& b = result.best_gains;
  html << "<!doctype html><html><head><meta charset='utf-8'><title>" << html_escape(o.title)
       << "</title><style>body{font-family:sans-serif;max-width:980px;margin:2em auto}"
          "img{width:100%;border:1px solid #ddd;margin:.5em 0}td,th{padding:.2em .8em}</style></head><body>"
       << "<h1>" << html_escape(o.title) << "</h1><table>"
       << "<tr><th></th><th>Kp</th><th>Ki</th><th>Kd</th><th>cost J</th><th>overshoot [%]</th></tr>"
       << "<tr><td>initial</td><td>" << number(result.initial_gains.kp) << "</td><td>"
       << number(result.initial_gains.ki) << "</td><td>" << number(result.initial_gains.kd)
       << "</td><td>" << number(result.initial_cost) << "</td><td>"
       << number(result.initial.standard.overshoot) << "</td></tr>"
       << "<tr><td>learned</td><td>" << number(b.kp) << "</td><td>" << number(b.ki) << "</td><td>"
       << number(b.kd) << "</td><td>" << number(result.best_cost) << "</td><td>"
       << number(result.best.standard.overshoot) << "</td></tr></table>"
       << "<p>" << (result.converged ? "converged" : "not converged") << " (" << html_escape(stop_text(result))
       << ") after " << result.cycles << " learning cycles, " << result.experiments
       << " experiments; max overshoot while learning " << number(result.max_overshoot_during_learning)
       << " %; " << result.unsafe_experiments << " unsafe experiments (" << result.aborted_experiments
       << " aborted).</p>" << verification_html(result.verification);
  for (const char* f : {"responses", "cost", "delta", "gains"})
    html << "<img src='" << f << ".svg' alt='" << f << "'>";
  if (surface) html << "<img src='surface.svg' alt='cost surface'>";
  html << "<p>Data: <a href='cycles.csv'>cycles.csv</a>, <a href='responses.csv'>responses.csv</a>, "
          "<a href='report.json'>report.json</a>.</p></body></html>\n";
  write_file_atomically(dir / "index.html", html.str());
}

}  // namespace uslc
