#include "pipeline/csv.h"

#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "core/error.h"

namespace tomosinter::pipeline {

namespace {
std::string Trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t\r\n");
  if (b == std::string::npos) return "";
  const auto e = s.find_last_not_of(" \t\r\n");
  return s.substr(b, e - b + 1);
}
std::vector<std::string> Split(const std::string& line) {
  std::vector<std::string> out;
  std::string cur;
  std::istringstream is(line);
  while (std::getline(is, cur, ',')) out.push_back(Trim(cur));
  if (!line.empty() && line.back() == ',') out.emplace_back();
  return out;
}
std::string Fmt(double v) { return FormatNumber(v); }
}  // namespace

std::string FormatNumber(double v) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.10g", v);
  return buf;
}

std::size_t CsvTable::Column(const std::string& name) const {
  const auto it = std::find(header.begin(), header.end(), name);
  if (it == header.end()) {
    std::string found;
    for (const auto& h : header) found += (found.empty() ? "" : ",") + h;
    throw FileError(path, "missing column '" + name + "' (found columns: " + found + ")");
  }
  return static_cast<std::size_t>(it - header.begin());
}

bool CsvTable::HasColumn(const std::string& name) const {
  return std::find(header.begin(), header.end(), name) != header.end();
}

CsvTable ReadCsv(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw FileError(path, "cannot open CSV file");
  CsvTable t;
  t.path = path;
  std::string line;
  std::size_t lineno = 0;
  while (std::getline(in, line)) {
    ++lineno;
    const std::string s = Trim(line);
    if (s.empty() || s[0] == '#') continue;
    if (t.header.empty()) {
      t.header = Split(s);
      continue;
    }
    const auto fields = Split(s);
    if (fields.size() != t.header.size())
      throw FileError(path, "line " + std::to_string(lineno) + " has " + std::to_string(fields.size()) +
                                " fields; the header has " + std::to_string(t.header.size()));
    std::vector<double> row(fields.size());
    for (std::size_t k = 0; k < fields.size(); ++k) {
      char* end = nullptr;
      errno = 0;
      row[k] = std::strtod(fields[k].c_str(), &end);
      if (fields[k].empty() || *end != '\0' || errno == ERANGE || !std::isfinite(row[k]))
        throw FileError(path, "line " + std::to_string(lineno) + ", column '" + t.header[k] +
                                  "': '" + fields[k] + "' is not a finite number");
    }
    t.rows.push_back(std::move(row));
  }
  if (t.header.empty()) throw FileError(path, "empty CSV file (expected a header row)");
  return t;
}

ParticleSet ReadParticlesCsv(const std::string& path) {
  const CsvTable t = ReadCsv(path);
  const auto ci = t.Column("id"), cx = t.Column("x"), cy = t.Column("y"), cz = t.Column("z"),
             cr = t.Column("r");
  if (t.rows.empty()) throw FileError(path, "no particles (header only)");
  ParticleSet p;
  p.reserve(static_cast<std::int64_t>(t.rows.size()));
  for (const auto& r : t.rows) {
    if (r[ci] != std::floor(r[ci]))
      throw FileError(path, "particle id " + Fmt(r[ci]) + " is not an integer");
    p.Add(static_cast<ParticleId>(r[ci]), Vec3(r[cx], r[cy], r[cz]), r[cr]);
    if (r[cr] > 1e-2)
      throw FileError(path, "particle " + Fmt(r[ci]) + " radius = " + Fmt(r[cr]) +
                                " m; radii must be in metres (< 1 cm); did you give micrometres?");
  }
  p.Validate(path);
  return p;
}

ContactSet ReadContactsCsv(const std::string& path) {
  const CsvTable t = ReadCsv(path);
  const auto ci = t.Column("i"), cj = t.Column("j");
  const bool has_h = t.HasColumn("overlap"), has_a = t.HasColumn("neck_radius");
  ContactSet c;
  for (const auto& r : t.rows) {
    const double a = has_a ? r[t.Column("neck_radius")] : 0.0;
    if (a < 0) throw FileError(path, "neck_radius = " + Fmt(a) + " < 0");
    c.Add(static_cast<ParticleId>(r[ci]), static_cast<ParticleId>(r[cj]),
          has_h ? r[t.Column("overlap")] : 0.0, a, a > 0 ? kContactNeck : kContactNone);
  }
  return c;
}

HeatingSchedule ReadScheduleCsv(const std::string& path) {
  const CsvTable t = ReadCsv(path);
  const auto ct = t.Column("time"), cT = t.Column("temperature");
  std::vector<double> time, temp;
  for (const auto& r : t.rows) {
    time.push_back(r[ct]);
    temp.push_back(r[cT]);
  }
  try {
    return HeatingSchedule(time, temp);
  } catch (const InputError& e) {
    throw FileError(path, e.what());
  }
}

void WriteFileAtomic(const std::string& path, const std::string& text) {
  namespace fs = std::filesystem;
  const fs::path target(path);
  std::error_code ec;
  if (target.has_parent_path()) fs::create_directories(target.parent_path(), ec);
  if (ec) throw FileError(path, "cannot create folder: " + ec.message());
  const std::string tmp = path + ".tmp-" + std::to_string(::getpid());
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) throw FileError(path, std::string("cannot write: ") + std::strerror(errno));
    out << text;
    out.flush();
    if (!out) {
      fs::remove(tmp, ec);
      throw FileError(path, "write failed (disk full?)");
    }
  }
  fs::rename(tmp, target, ec);
  if (ec) {
    fs::remove(tmp, ec);
    throw FileError(path, "cannot move the finished file into place: " + ec.message());
  }
}

void EnsureParentFolder(const std::string& path) {
  const std::filesystem::path parent = std::filesystem::path(path).parent_path();
  if (parent.empty()) return;
  std::error_code ec;
  std::filesystem::create_directories(parent, ec);
  if (ec) throw FileError(path, "cannot create its folder: " + ec.message());
}

std::string ParticlesCsv(const ParticleSet& p, double vox, const Vec3& origin_m) {
  std::ostringstream os;
  os << "id,x,y,z,r";
  if (vox > 0) os << ",x_vox,y_vox,z_vox,r_vox";
  const bool q = !p.quality.empty();
  if (q) os << ",fit_residual,centre_sigma,radius_sigma,num_profiles";
  os << ",flags\n";
  for (std::int64_t k = 0; k < p.size(); ++k) {
    const Vec3& x = p.position_m[k];
    os << p.id[k] << ',' << Fmt(x.x()) << ',' << Fmt(x.y()) << ',' << Fmt(x.z()) << ','
       << Fmt(p.radius_m[k]);
    if (vox > 0) {
      const Vec3 i = (x - origin_m) / vox;
      os << ',' << Fmt(i.x()) << ',' << Fmt(i.y()) << ',' << Fmt(i.z()) << ',' << Fmt(p.radius_m[k] / vox);
    }
    if (q) {
      const auto& qq = p.quality[k];
      os << ',' << Fmt(qq.fit_residual_m) << ',' << Fmt(qq.centre_sigma_m) << ','
         << Fmt(qq.radius_sigma_m) << ',' << qq.num_profiles;
    }
    os << ',' << p.flags[k] << '\n';
  }
  return os.str();
}

std::string ContactsCsv(const ContactSet& c) {
  std::ostringstream os;
  const bool ev = !c.evidence.empty(), pr = !c.probability.empty();
  os << "i,j,overlap,neck_radius,flags" << (ev ? ",evidence" : "") << (pr ? ",probability" : "") << "\n";
  for (std::int64_t k = 0; k < c.size(); ++k) {
    os << c.i[k] << ',' << c.j[k] << ',' << Fmt(c.overlap_m[k]) << ',' << Fmt(c.neck_radius_m[k]) << ','
       << c.flags[k];
    if (ev) os << ',' << Fmt(c.evidence[k]);
    if (pr) os << ',' << Fmt(c.probability[k]);
    os << '\n';
  }
  return os.str();
}

std::string MarkersCsv(const MarkerSet& m) {
  std::ostringstream os;
  os << "particle,dx,dy,dz,width,depth,shape\n";
  for (std::int64_t k = 0; k < m.size(); ++k) {
    const Vec3& d = m.direction_body[k];
    os << m.particle[k] << ',' << Fmt(d.x()) << ',' << Fmt(d.y()) << ',' << Fmt(d.z()) << ',' << Fmt(m.width_m[k])
       << ',' << Fmt(m.depth_m[k]) << ',' << static_cast<int>(m.shape[k]) << '\n';
  }
  return os.str();
}

std::string CurveCsv(const Curve& c) {
  std::ostringstream os;
  os << "time,value" << (c.sigma.empty() ? "" : ",sigma") << '\n';
  for (std::size_t k = 0; k < c.size(); ++k) {
    os << Fmt(c.time_s[k]) << ',' << Fmt(c.value[k]);
    if (!c.sigma.empty()) os << ',' << Fmt(c.sigma[k]);
    os << '\n';
  }
  return os.str();
}

}  // namespace tomosinter::pipeline
