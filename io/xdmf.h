// XDMF 3 index of an experiment store, so ParaView opens its particle sets: each series (scans, truth
// scans, each simulation's frames) becomes a temporal collection of Polyvertex point sets whose
// geometry (X_Y_Z, metres) and attributes (r, id, material, flags, quaternion, quality columns)
// reference the store's HDF5 column datasets. Contacts are not exported. The Polyvertex connectivity
// (0..n-1) goes to a small sidecar `<xdmf stem>.connectivity.h5` beside the XDMF file; the store itself
// is not modified.
#pragma once

#include <string>

namespace tomosinter {

// Writes `xdmf_path` for the store at `store_path` (the store is referenced by a path relative to the
// XDMF file's folder). Empty particle sets are skipped. Throws FileError. Rewrite it after the store
// changes.
void WriteXdmf(const std::string& store_path, const std::string& xdmf_path);

}  // namespace tomosinter
