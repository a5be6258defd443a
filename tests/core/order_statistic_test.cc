#include "core/order_statistic.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <vector>

namespace bipm {
namespace {

// The reference: sort a copy and read position k.
double BySorting(std::vector<double> a, size_t k) {
  std::sort(a.begin(), a.end());
  return a[k];
}

TEST(KthSmallestTest, MatchesAFullSortOverManyDistributions) {
  std::mt19937_64 rng(17);
  std::lognormal_distribution<double> spread(-3.0, 1.5);
  std::uniform_int_distribution<int> small(0, 5);
  for (int trial = 0; trial < 200; ++trial) {
    const size_t n = 1 + rng() % 5000;
    std::vector<double> a(n);
    for (double& v : a) {
      switch (trial % 4) {
        case 0:
          v = spread(rng);
          break;  // residual-like, many binades
        case 1:
          v = small(rng) * 0.25;
          break;  // heavy ties, zeros
        case 2:
          v = 1.0 + spread(rng) * 1e-9;
          break;  // one bucket holds nearly all
        default:
          v = std::ldexp(1.0, -static_cast<int>(rng() % 1000));
          break;
      }
    }
    for (size_t k : {size_t{0}, n / 2, n - 1, static_cast<size_t>(rng() % n)}) {
      std::vector<double> b = a;
      EXPECT_EQ(KthSmallest(&b, k), BySorting(a, k)) << "trial " << trial << " k " << k;
      std::sort(b.begin(), b.end());
      std::vector<double> sorted = a;
      std::sort(sorted.begin(), sorted.end());
      EXPECT_EQ(b, sorted) << "the values themselves are kept";
    }
  }
}

TEST(KthSmallestTest, NegativeValuesTakeThePlainWay) {
  std::vector<double> a = {3.0, -1.0, 2.0, -0.0, 0.5};
  EXPECT_EQ(KthSmallest(&a, 0), -1.0);
  std::vector<double> b = {3.0, -1.0, 2.0, 0.0, 0.5};
  EXPECT_EQ(KthSmallest(&b, 2), 0.5);
  std::vector<double> c = {1.0, 2.0};
  EXPECT_THROW(KthSmallest(&c, 2), std::exception);
}

}  // namespace
}  // namespace bipm
