#include "cases.h"

namespace bench_fusion {

std::vector<CaseSpec> make_cases(const Options& o) {
  std::vector<CaseSpec> cases;
  for (const int64_t n : o.sizes) {
    for (const ff::VoxelStorage storage : o.storages) {
      for (const ff::MergeScheme scheme :
           {ff::MergeScheme::kAverage, ff::MergeScheme::kMinimum, ff::MergeScheme::kExp}) {
        cases.push_back(CaseSpec{n, scheme, storage});
      }
    }
  }
  return cases;
}

}  // namespace bench_fusion
