// Private: encoding of core types as HDF5 groups of column datasets (one 1-D dataset per column, each
// with a `units` attribute; the group's `columns` attribute lists them in order). Layout documented in
// docs/hdf5-schema.md.
#pragma once

#include <string>

#include "io/internal/h5.h"
#include "io/store.h"

namespace tomosinter::store_internal {

void WriteParticles(hid_t group, const ParticleSet& p);
ParticleSet ReadParticles(hid_t group);
void WriteContacts(hid_t group, const ContactSet& c);
ContactSet ReadContacts(hid_t group);
void WriteMarkers(hid_t group, const MarkerSet& m);
MarkerSet ReadMarkers(hid_t group);
// A scan group: ScanInfo and measurements as attributes, particles/contacts/markers subgroups.
void WriteScanGroup(hid_t group, const Scan& scan);
Scan ReadScanGroup(hid_t group);
void WriteCurveGroup(hid_t group, const Curve& curve);
Curve ReadCurveGroup(hid_t group, const std::string& name);
void WriteTableGroup(hid_t group, const Table& table);
Table ReadTableGroup(hid_t group);

}  // namespace tomosinter::store_internal
