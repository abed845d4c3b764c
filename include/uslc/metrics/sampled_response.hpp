#pragma once
//! A sampled step response as every indicator reads it: views of its samples, no ownership.

#include <span>

namespace uslc {

//! A sampled response, as recorded by an experiment or streamed from a real loop.
struct SampledResponse {
  std::span<const double> t;  //!< [s], strictly increasing
  std::span<const double> y;  //!< measured output
  std::span<const double> u;  //!< control input (may be empty)
  double t0 = 0.0;            //!< step time [s]
  double amplitude = 1.0;     //!< reference step y*
  double duration = 0.0;      //!< the requested window [s]; 0 means t.back()
  bool diverged = false;      //!< the experiment stopped early
};

}  // namespace uslc
