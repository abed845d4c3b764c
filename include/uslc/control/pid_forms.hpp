#pragma once
//! The PID's gains in the other form drives and PLCs take: the standard (ideal, ISA) form
//! C(s) = Kp (1 + 1/(Ti s) + Td s/(Tf s + 1)), the same controller as the parallel form
//! Kp + Ki/s + Kd N s/(s + N) of control/pid.hpp.

#include "uslc/control/pid.hpp"

namespace uslc {

struct StandardPidGains {
  double kp = 0.0;  //!< proportional gain (the same in both forms)
  double ti = 0.0;  //!< integral time Kp/Ki [s]; +inf without integral action (Ki = 0)
  double td = 0.0;  //!< derivative time Kd/Kp [s]
  double tf = 0.0;  //!< derivative filter time constant 1/N [s]
};

//! Ti = Kp/Ki, Td = Kd/Kp, Tf = 1/N. With Kp = 0 the standard form does not exist: Ti and Td are
//! NaN (Tf is still 1/N).
StandardPidGains standard_form(const PidGains& gains) noexcept;

}  // namespace uslc
