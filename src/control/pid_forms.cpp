#include "uslc/control/pid_forms.hpp"

#include <limits>

namespace uslc {

StandardPidGains standard_form(const PidGains& g) noexcept {
  constexpr double nan = std::numeric_limits<double>::quiet_NaN();
  StandardPidGains s;
  s.kp = g.kp;
  s.tf = 1.0 / g.n;
  if (g.kp == 0.0) {
    s.ti = s.td = nan;
    return s;
  }
  s.ti = g.ki == 0.0 ? std::numeric_limits<double>::infinity() : g.kp / g.ki;
  s.td = g.kd / g.kp;
  return s;
}

}  // namespace uslc
