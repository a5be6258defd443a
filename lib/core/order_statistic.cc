#include "core/order_statistic.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>

#include "core/error.h"

namespace bipm {
namespace {

uint32_t TopBits(double v) {
  uint64_t bits;
  std::memcpy(&bits, &v, sizeof bits);
  return static_cast<uint32_t>(bits >> 48);
}

}  // namespace

double KthSmallest(std::vector<double>* a, size_t k) {
  BIPM_CHECK(k < a->size(), "KthSmallest: k = ", k, " but only ", a->size(), " values");
  std::vector<uint32_t> count(1u << 16, 0);
  for (double v : *a) {
    if (!(v >= 0.0) || std::signbit(v)) {
      std::nth_element(a->begin(), a->begin() + static_cast<std::ptrdiff_t>(k), a->end());
      return (*a)[k];
    }
    ++count[TopBits(v)];
  }
  uint32_t bucket = 0;
  size_t below = 0;
  while (below + count[bucket] <= k) {
    below += count[bucket++];
  }
  const auto end =
      std::partition(a->begin(), a->end(), [&](double v) { return TopBits(v) == bucket; });
  std::nth_element(a->begin(), a->begin() + static_cast<std::ptrdiff_t>(k - below), end);
  return (*a)[k - below];
}

}  // namespace bipm
