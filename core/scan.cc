#include "core/scan.h"

#include "core/error.h"

namespace tomosinter {

void ScanSeries::Validate(const std::string& what) const {
  for (std::size_t k = 1; k < scans.size(); ++k) {
    if (!(scans[k].info.time_s > scans[k - 1].info.time_s))
      throw InputError(what + ": scan " + std::to_string(k) + " time " +
                       internal::ToString(scans[k].info.time_s) +
                       " s is not after the previous scan's (times must increase)");
  }
}

}  // namespace tomosinter
