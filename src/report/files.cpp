#include "uslc/report/files.hpp"

#include <cstdio>
#include <string>

namespace uslc {

std::string response_csv(const StepResponse& r) {
  std::string out = "t,r,y,u\n";
  out.reserve(out.size() + r.t.size() * 80);
  char line[128];
  for (std::size_t i = 0; i < r.t.size(); ++i) {
    const int n = std::snprintf(line, sizeof line, "%.17g,%.17g,%.17g,%.17g\n", r.t[i], r.r[i],
                                r.y[i], r.u[i]);
    out.append(line, static_cast<std::size_t>(n));
  }
  return out;
}

}  // namespace uslc
