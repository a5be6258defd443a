#include "core/parallel.h"

#include <tbb/global_control.h>
#include <tbb/info.h>

#include "core/error.h"

namespace bipm {
namespace {
std::unique_ptr<tbb::global_control> g_control;
int g_threads = 0;
}  // namespace

void SetThreadCount(int threads) {
  BIPM_CHECK(threads >= 0, "--threads must be >= 0, got ", threads);
  g_threads = threads == 0 ? tbb::info::default_concurrency() : threads;
  g_control = std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism,
                                                    static_cast<size_t>(g_threads));
}

int GetThreadCount() { return g_threads == 0 ? tbb::info::default_concurrency() : g_threads; }

}  // namespace bipm
