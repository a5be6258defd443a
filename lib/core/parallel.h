// Thread count control. All parallel code uses TBB; the CLI's --threads sets a
// global limit here once.
#pragma once

#include <memory>

namespace bipm {

// 0 means "all hardware threads". Keeps the limit alive until the next call.
void SetThreadCount(int threads);
int GetThreadCount();

}  // namespace bipm
