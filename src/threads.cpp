// hyperskin: thread count. API and license in hyperskin.h.
#include "internal.h"

#include <omp.h>

namespace hyperskin {

int threadCount(int threads) { return threads > 0 ? threads : omp_get_num_procs(); }

}  // namespace hyperskin
