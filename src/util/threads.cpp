// hyperskin: thread count and deterministic parallel loops. API and license in hyperskin.h.
#include "util/util.h"

#include <omp.h>

namespace hyperskin {

int threadCount(int threads) { return threads > 0 ? threads : omp_get_num_procs(); }

void parallelChunks(int count, int chunk, const std::function<void(int, int, int)>& body) {
    const int chunks = (count + chunk - 1) / chunk;
#pragma omp parallel for schedule(dynamic) if (chunks > 1)
    for (int c = 0; c < chunks; ++c) body(c, c * chunk, std::min(count, (c + 1) * chunk));
}

}  // namespace hyperskin
