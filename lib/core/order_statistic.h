// The k-th smallest of many doubles, faster than std::nth_element where they
// are non-negative (robust scales: medians of absolute residuals).
#pragma once

#include <cstddef>
#include <vector>

namespace bipm {

// The k-th smallest value of *a (k < a->size()), the value std::nth_element
// puts at position k; the order of *a is lost. Non-negative doubles order as
// their IEEE bit patterns do, so one counting pass over the top 16 bits finds
// the bucket that holds it and nth_element runs on that bucket alone.
// Values that are negative or NaN fall back to nth_element on all of *a.
double KthSmallest(std::vector<double>* a, size_t k);

}  // namespace bipm
