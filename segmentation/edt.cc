#include "segmentation/edt.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

namespace tomosinter {
namespace {

// Scratch of one 1-D transform of up to n samples.
struct Envelope {
  std::vector<std::int64_t> v;
  std::vector<double> fv, z;
  std::vector<std::uint32_t> f, d;
  void Resize(std::int64_t n) {
    v.resize(n + 2);
    fv.resize(n + 2);
    z.resize(n + 3);
    f.resize(n);
    d.resize(n);
  }
};

// d[q] = min_p (q - p)^2 + f[p] over samples p (f < infinity) and optional zero sites at -1 and n.
void Transform1d(std::int64_t n, bool lo_bg, bool hi_bg, Envelope& e) {
  const double inf = std::numeric_limits<double>::infinity();
  std::int64_t k = -1;
  std::int64_t* v = e.v.data();
  double* fv = e.fv.data();
  double* z = e.z.data();
  auto push = [&](std::int64_t q, double fq) {
    double s = -inf;
    while (k >= 0) {
      s = ((fq + static_cast<double>(q * q)) - (fv[k] + static_cast<double>(v[k] * v[k]))) /
          (2.0 * static_cast<double>(q - v[k]));
      if (s <= z[k]) {
        --k;
      } else {
        break;
      }
    }
    if (k < 0) {
      k = 0;
      v[0] = q;
      fv[0] = fq;
      z[0] = -inf;
      z[1] = inf;
      return;
    }
    ++k;
    v[k] = q;
    fv[k] = fq;
    z[k] = s;
    z[k + 1] = inf;
  };
  if (lo_bg) push(-1, 0.0);
  for (std::int64_t q = 0; q < n; ++q) {
    if (e.f[q] < kEdtInfinity) push(q, static_cast<double>(e.f[q]));
  }
  if (hi_bg) push(n, 0.0);
  if (k < 0) {
    std::fill(e.d.begin(), e.d.begin() + n, kEdtInfinity);
    return;
  }
  std::int64_t j = 0;
  for (std::int64_t q = 0; q < n; ++q) {
    while (z[j + 1] < static_cast<double>(q)) ++j;
    const double dq = static_cast<double>((q - v[j]) * (q - v[j])) + fv[j];
    e.d[q] = dq >= kEdtInfinity ? kEdtInfinity : static_cast<std::uint32_t>(dq);
  }
}

constexpr std::int64_t kTile = 16;  // columns gathered together for the strided passes

}  // namespace

void SquaredEdt(const Volume<std::uint8_t>& mask, const EdtBorder& border, Volume<std::uint32_t>& out) {
  const std::int64_t nx = mask.nx(), ny = mask.ny(), nz = mask.nz();
  if (out.shape() != mask.shape()) out = Volume<std::uint32_t>(mask.shape(), 0u);
  out.CopyGeometryFrom(mask);
  if (mask.empty()) return;
  const std::uint8_t* m = mask.data();
  std::uint32_t* o = out.data();

  // Pass x: 1-D distance to the nearest background sample of the line (binary input).
#pragma omp parallel for schedule(static)
  for (std::int64_t line = 0; line < ny * nz; ++line) {
    const std::uint8_t* ml = m + line * nx;
    std::uint32_t* ol = o + line * nx;
    const std::int64_t none = std::numeric_limits<std::int64_t>::min() / 4;
    std::int64_t last = border[0] ? -1 : none;
    for (std::int64_t x = 0; x < nx; ++x) {
      if (ml[x] == 0) last = x;
      const std::int64_t dist = last == none ? -1 : x - last;
      ol[x] = dist < 0 ? kEdtInfinity : static_cast<std::uint32_t>(std::min<std::int64_t>(dist * dist, kEdtInfinity));
    }
    std::int64_t next = border[1] ? nx : -1;
    for (std::int64_t x = nx - 1; x >= 0; --x) {
      if (ml[x] == 0) next = x;
      if (next < 0) continue;
      const std::int64_t dist = next - x;
      const std::uint32_t d2 = static_cast<std::uint32_t>(std::min<std::int64_t>(dist * dist, kEdtInfinity));
      if (d2 < ol[x]) ol[x] = d2;
    }
  }

  // Pass y: per slice z, tiles of kTile columns.
#pragma omp parallel
  {
    std::vector<Envelope> env(kTile);
    for (auto& e : env) e.Resize(ny);
#pragma omp for schedule(static)
    for (std::int64_t z = 0; z < nz; ++z) {
      for (std::int64_t x0 = 0; x0 < nx; x0 += kTile) {
        const std::int64_t nb = std::min(kTile, nx - x0);
        for (std::int64_t y = 0; y < ny; ++y) {
          const std::uint32_t* row = o + x0 + nx * (y + ny * z);
          for (std::int64_t b = 0; b < nb; ++b) env[b].f[y] = row[b];
        }
        for (std::int64_t b = 0; b < nb; ++b) Transform1d(ny, border[2], border[3], env[b]);
        for (std::int64_t y = 0; y < ny; ++y) {
          std::uint32_t* row = o + x0 + nx * (y + ny * z);
          for (std::int64_t b = 0; b < nb; ++b) row[b] = env[b].d[y];
        }
      }
    }
  }

  // Pass z: per row y, tiles of kTile columns.
#pragma omp parallel
  {
    std::vector<Envelope> env(kTile);
    for (auto& e : env) e.Resize(nz);
#pragma omp for schedule(static)
    for (std::int64_t y = 0; y < ny; ++y) {
      for (std::int64_t x0 = 0; x0 < nx; x0 += kTile) {
        const std::int64_t nb = std::min(kTile, nx - x0);
        for (std::int64_t z = 0; z < nz; ++z) {
          const std::uint32_t* row = o + x0 + nx * (y + ny * z);
          for (std::int64_t b = 0; b < nb; ++b) env[b].f[z] = row[b];
        }
        for (std::int64_t b = 0; b < nb; ++b) Transform1d(nz, border[4], border[5], env[b]);
        for (std::int64_t z = 0; z < nz; ++z) {
          std::uint32_t* row = o + x0 + nx * (y + ny * z);
          for (std::int64_t b = 0; b < nb; ++b) row[b] = env[b].d[z];
        }
      }
    }
  }
}

Volume<std::uint32_t> SquaredEdtBruteForce(const Volume<std::uint8_t>& mask, const EdtBorder& border) {
  const std::int64_t nx = mask.nx(), ny = mask.ny(), nz = mask.nz();
  std::vector<std::array<std::int64_t, 3>> bg;
  for (std::int64_t z = 0; z < nz; ++z)
    for (std::int64_t y = 0; y < ny; ++y)
      for (std::int64_t x = 0; x < nx; ++x)
        if (mask(x, y, z) == 0) bg.push_back({x, y, z});
  // Virtual background planes just outside the faces.
  const std::array<std::int64_t, 3> n{nx, ny, nz};
  for (int f = 0; f < 6; ++f) {
    if (!border[f]) continue;
    const int a = f / 2;
    const std::int64_t c = (f % 2 == 0) ? -1 : n[a];
    const int b1 = (a + 1) % 3, b2 = (a + 2) % 3;
    for (std::int64_t u = 0; u < n[b1]; ++u)
      for (std::int64_t w = 0; w < n[b2]; ++w) {
        std::array<std::int64_t, 3> p{};
        p[a] = c;
        p[b1] = u;
        p[b2] = w;
        bg.push_back(p);
      }
  }
  Volume<std::uint32_t> out(mask.shape(), kEdtInfinity);
  for (std::int64_t z = 0; z < nz; ++z)
    for (std::int64_t y = 0; y < ny; ++y)
      for (std::int64_t x = 0; x < nx; ++x) {
        std::int64_t best = kEdtInfinity;
        for (const auto& p : bg) {
          const std::int64_t d = (x - p[0]) * (x - p[0]) + (y - p[1]) * (y - p[1]) + (z - p[2]) * (z - p[2]);
          best = std::min(best, d);
        }
        out(x, y, z) = static_cast<std::uint32_t>(best);
      }
  return out;
}

}  // namespace tomosinter
