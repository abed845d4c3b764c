// The plant distribution: reproducible, every family present, parameters in the stated ranges.

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <set>

#include "uslc/plant/state_space.hpp"
#include "uslc/training/plant_families.hpp"

namespace uslc {
namespace {

std::vector<double> pole_real_parts(const TransferFunction& tf) {
  const StateSpace ss = to_state_space(tf);
  std::vector<double> out;
  if (ss.states() == 0) return out;
  const Eigen::VectorXcd poles = ss.a.eigenvalues();
  for (const auto& p : poles) out.push_back(p.real());
  return out;
}

std::vector<PlantSample> draw(std::uint64_t seed, int count, const FamilyOptions& options = {}) {
  std::mt19937_64 rng(seed);
  std::vector<PlantSample> out;
  for (int i = 0; i < count; ++i) out.push_back(sample_plant(rng, options));
  return out;
}

TEST(Families, NamesAreStableAndRoundTrip) {
  std::set<std::string_view> names;
  for (PlantFamily f : all_plant_families()) {
    names.insert(family_name(f));
    EXPECT_EQ(family_from_name(family_name(f)), f);
  }
  EXPECT_EQ(names.size(), kPlantFamilyCount);
  EXPECT_EQ(family_name(PlantFamily::first_order_delay), "first_order_delay");
  EXPECT_EQ(family_name(PlantFamily::unstable), "unstable");
  EXPECT_FALSE(family_from_name("no_such_family").has_value());
}

TEST(Families, SamplerIsReproducible) {
  const auto a = draw(42, 50);
  const auto b = draw(42, 50);
  const auto c = draw(43, 50);
  int same_as_other_seed = 0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i].description, b[i].description);
    EXPECT_EQ(a[i].model.num, b[i].model.num);
    EXPECT_EQ(a[i].model.den, b[i].model.den);
    EXPECT_EQ(a[i].model.delay, b[i].model.delay);
    same_as_other_seed += a[i].description == c[i].description;
  }
  EXPECT_EQ(same_as_other_seed, 0);
}

TEST(Families, DeriveSeedIsDeterministicAndSpreads) {
  EXPECT_EQ(derive_seed(1, 7), derive_seed(1, 7));
  std::set<std::uint64_t> seen;
  for (std::uint64_t s = 0; s < 4; ++s)
    for (std::uint64_t i = 0; i < 1000; ++i) seen.insert(derive_seed(s, i));
  EXPECT_EQ(seen.size(), 4000u);
}

TEST(Families, AllPresentWithGainsAndTimeScalesOverTheDecades) {
  const FamilyOptions options;
  const auto samples = draw(7, 2000, options);
  std::map<PlantFamily, int> count;
  double g_lo = 1e300, g_hi = 0.0, t_lo = 1e300, t_hi = 0.0;
  for (const PlantSample& s : samples) {
    ++count[s.family];
    EXPECT_EQ(s.family_name, family_name(s.family));
    EXPECT_GE(s.gain, options.gain_min);
    EXPECT_LE(s.gain, options.gain_max);
    EXPECT_GE(s.time_scale, options.time_scale_min);
    EXPECT_LE(s.time_scale, options.time_scale_max);
    g_lo = std::min(g_lo, s.gain);
    g_hi = std::max(g_hi, s.gain);
    t_lo = std::min(t_lo, s.time_scale);
    t_hi = std::max(t_hi, s.time_scale);
    EXPECT_FALSE(s.description.empty());
    EXPECT_NE(s.description.find(s.family_name), std::string::npos);
  }
  EXPECT_EQ(count.size(), kPlantFamilyCount);
  for (const auto& [family, n] : count) EXPECT_GT(n, 100) << family_name(family);
  EXPECT_GT(std::log10(g_hi / g_lo), 3.8);  // 0.01 .. 100: four decades
  EXPECT_GT(std::log10(t_hi / t_lo), 2.8);  // 0.01 .. 10 s: three decades
}

TEST(Families, DcGainsFollowTheSampledGainWithinTheBias) {
  // Every numerator and denominator coefficient is biased by at most 20 %, so the DC gain is
  // within [0.8/1.2, 1.2/0.8] of K (the second order G2B-like family: -K).
  int unstable = 0;  // the sign check below ran
  for (const PlantSample& s : draw(11, 600)) {
    if (s.family == PlantFamily::integrating) {
      EXPECT_TRUE(std::isinf(s.model.dc_gain()));
      continue;
    }
    const double ratio = std::abs(s.model.dc_gain()) / s.gain;
    EXPECT_GE(ratio, 0.8 / 1.2 - 1e-9) << s.description;
    EXPECT_LE(ratio, 1.2 / 0.8 + 1e-9) << s.description;
    if (s.family == PlantFamily::unstable) {
      EXPECT_LT(s.model.dc_gain(), 0.0) << s.description;
      ++unstable;
    }
  }
  EXPECT_GE(unstable, 1);
}

TEST(Families, StabilityAsStated) {
  for (const PlantSample& s : draw(5, 1000)) {
    const std::vector<double> re = pole_real_parts(s.model);
    const double worst = *std::max_element(re.begin(), re.end());
    switch (s.family) {
      case PlantFamily::unstable:
        // A pole in the right half plane; the denominator's constant term is negative (G2B).
        EXPECT_GT(worst, 0.0) << s.description;
        EXPECT_LT(s.model.den.back(), 0.0) << s.description;
        break;
      case PlantFamily::integrating:
        EXPECT_EQ(s.model.den.back(), 0.0) << s.description;
        EXPECT_LT(worst, 1e-9 / s.time_scale) << s.description;
        break;
      default:
        EXPECT_LT(worst, 0.0) << s.description;
    }
  }
}

TEST(Families, ShapesAndParameterRanges) {
  FamilyOptions nominal;
  nominal.relative_bias = 0.0;  // the family's own ranges, before the bias
  std::mt19937_64 rng(99);
  for (int i = 0; i < 200; ++i) {
    for (PlantFamily f : all_plant_families()) {
      const PlantSample s = sample_plant(f, rng, nominal);
      ASSERT_EQ(s.family, f);
      const TransferFunction& g = s.model;
      const double t = s.time_scale;
      EXPECT_NEAR(g.den.front(), 1.0, 1e-12);  // monic, as eq. (26) with c4 = 1
      switch (f) {
        case PlantFamily::first_order_delay:
          ASSERT_EQ(g.order(), 1);
          EXPECT_NEAR(g.den[1], 1.0 / t, 1e-9 / t);
          EXPECT_GE(g.delay / t, 0.05 - 1e-12);
          EXPECT_LE(g.delay / t, 2.0 + 1e-12);
          EXPECT_TRUE(s.plant.is_lti());
          EXPECT_NEAR(s.plant.delay(), g.delay, 1e-15);
          break;
        case PlantFamily::second_order: {
          ASSERT_EQ(g.order(), 2);
          const double zeta = g.den[1] / (2.0 * std::sqrt(g.den[2]));
          EXPECT_GE(zeta, 0.05 - 1e-9);
          EXPECT_LE(zeta, 2.0 + 1e-9);
          EXPECT_NEAR(std::sqrt(g.den[2]) * t, 1.0, 1e-9);
          break;
        }
        case PlantFamily::lag_chain:
          EXPECT_GE(g.order(), 2);
          EXPECT_LE(g.order(), 4);
          for (double re : pole_real_parts(g)) EXPECT_LT(re, 0.0);
          break;
        case PlantFamily::integrating:
          ASSERT_EQ(g.order(), 2);
          EXPECT_EQ(g.den[2], 0.0);
          break;
        case PlantFamily::nonminimum_phase:
          ASSERT_EQ(g.num.size(), 2u);
          EXPECT_GT(-g.num[1] / g.num[0], 0.0);  // the zero is in the right half plane
          break;
        case PlantFamily::lightly_damped: {
          ASSERT_EQ(g.order(), 3);
          // The complex pair's damping ratio.
          const StateSpace ss = to_state_space(g);
          const Eigen::VectorXcd poles = ss.a.eigenvalues();
          double zeta = 1.0;
          for (const auto& p : poles)
            if (std::abs(p.imag()) > 0.0) zeta = -p.real() / std::abs(p);
          EXPECT_GE(zeta, 0.02 - 1e-6);
          EXPECT_LE(zeta, 0.15 + 1e-6);
          break;
        }
        case PlantFamily::fourth_order:
          EXPECT_EQ(g.order(), 4);
          EXPECT_EQ(g.num.size(), 3u);  // c1 s^2 + c2 s + c3
          for (double c : g.den) EXPECT_GT(c, 0.0);
          break;
        case PlantFamily::unstable:
          EXPECT_TRUE(g.order() == 4 || g.order() == 2);
          EXPECT_LT(g.den.back(), 0.0);
          break;
        case PlantFamily::pendulum:
        case PlantFamily::duffing:
          EXPECT_FALSE(s.plant.is_lti());
          ASSERT_EQ(g.order(), 2);
          EXPECT_NEAR(g.dc_gain(), s.gain, 1e-9 * s.gain);
          EXPECT_NEAR(std::sqrt(g.den[2]) * t, 1.0, 1e-9);
          break;
      }
      if (f != PlantFamily::integrating && f != PlantFamily::unstable) {
        EXPECT_NEAR(g.dc_gain(), s.gain, 1e-9 * s.gain) << s.description;
      }
    }
  }
}

TEST(Families, OptionsAreValidated) {
  std::mt19937_64 rng(1);
  FamilyOptions bad;
  bad.gain_min = 0.0;
  EXPECT_THROW(sample_plant(rng, bad), std::invalid_argument);
  bad = {};
  bad.time_scale_max = 0.001;
  EXPECT_THROW(sample_plant(rng, bad), std::invalid_argument);
  bad = {};
  bad.relative_bias = 1.0;
  EXPECT_THROW(sample_plant(rng, bad), std::invalid_argument);
}

}  // namespace
}  // namespace uslc
