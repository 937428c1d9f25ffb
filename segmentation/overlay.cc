#include "segmentation/overlay.h"

#include <algorithm>
#include <cmath>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "core/error.h"

namespace tomosinter {

void OverlayOptions::Check() const {
  CheckOption(axis >= 0 && axis <= 2, "overlay.axis", axis, "0, 1 or 2");
  CheckOption(scale >= 1 && scale <= 8, "overlay.scale", scale, "1..8");
  CheckOption(grey_hi >= grey_lo, "overlay.grey_hi", grey_hi, ">= grey_lo");
}

namespace {

void Save(const std::string& path, const cv::Mat& img) {
  bool ok = false;
  try {
    ok = cv::imwrite(path, img);
  } catch (const cv::Exception& e) {
    throw FileError(path, std::string("cannot write PNG: ") + e.what());
  }
  if (!ok) throw FileError(path, "cannot write PNG");
}

}  // namespace

void WriteOverlayPng(const AnyVolume& volume, const Scan& scan, const OverlayOptions& o, const std::string& path) {
  o.Check();
  const Shape3 shape = ShapeOfAny(volume);
  const std::int64_t n[3] = {shape.nx, shape.ny, shape.nz};
  const int ua = o.axis == 0 ? 1 : 0, va = o.axis == 2 ? 1 : 2;  // image x, y axes
  const std::int64_t slice = o.slice < 0 ? n[o.axis] / 2 : o.slice;
  CheckOption(slice < n[o.axis], "overlay.slice", slice, "inside the volume along the axis");
  const int w = static_cast<int>(n[ua]), h = static_cast<int>(n[va]);
  cv::Mat grey(h, w, CV_64F);
  double lo = o.grey_lo, hi = o.grey_hi;
  std::visit(
      [&](const auto& v) {
        for (int y = 0; y < h; ++y)
          for (int x = 0; x < w; ++x) {
            std::int64_t p[3];
            p[o.axis] = slice;
            p[ua] = x;
            p[va] = y;
            grey.at<double>(y, x) = static_cast<double>(v(p[0], p[1], p[2]));
          }
      },
      volume);
  if (hi <= lo) cv::minMaxLoc(grey, &lo, &hi);
  cv::Mat img8;
  grey.convertTo(img8, CV_8U, 255.0 / std::max(hi - lo, 1e-12), -255.0 * lo / std::max(hi - lo, 1e-12));
  cv::Mat img;
  cv::cvtColor(img8, img, cv::COLOR_GRAY2BGR);
  if (o.scale > 1) cv::resize(img, img, cv::Size(), o.scale, o.scale, cv::INTER_NEAREST);
  const double s = o.scale;
  const double vs = std::visit([](const auto& v) { return v.voxel_size_m(); }, volume);
  const Vec3 origin = std::visit([](const auto& v) { return v.origin_m(); }, volume);
  auto to_vox = [&](const Vec3& m) { return ((m - origin) / vs).eval(); };
  auto pixel = [&](const Vec3& pv) { return cv::Point2d((pv[ua] + 0.5) * s - 0.5, (pv[va] + 0.5) * s - 0.5); };
  const auto& ps = scan.particles;
  for (std::int64_t k = 0; k < ps.size(); ++k) {
    const Vec3 c = to_vox(ps.position_m[k]);
    const double r = ps.radius_m[k] / vs;
    const double d = slice - c[o.axis];
    if (std::abs(d) >= r) continue;
    const double rc = std::sqrt(r * r - d * d);
    const bool poor = !ps.flags.empty() && (ps.flags[k] & kParticlePoorFit);
    const cv::Scalar colour = poor ? cv::Scalar(0, 128, 255) : cv::Scalar(0, 0, 255);
    constexpr int kShift = 4;  // sub-pixel drawing
    const cv::Point2d pc = pixel(c);
    cv::circle(img, cv::Point(static_cast<int>(pc.x * 16), static_cast<int>(pc.y * 16)),
               static_cast<int>(rc * s * 16), colour, 1, cv::LINE_AA, kShift);
    if (o.draw_ids)
      cv::putText(img, std::to_string(ps.id[k]), cv::Point(static_cast<int>(pc.x) - 6, static_cast<int>(pc.y) + 4),
                  cv::FONT_HERSHEY_PLAIN, 0.8, cv::Scalar(255, 255, 0), 1, cv::LINE_AA);
  }
  if (o.draw_contacts) {
    const auto& cs = scan.contacts;
    for (std::int64_t k = 0; k < cs.size(); ++k) {
      const auto a = ps.IndexOf(cs.i[k]), b = ps.IndexOf(cs.j[k]);
      if (a < 0 || b < 0) continue;
      const Vec3 ca = to_vox(ps.position_m[a]), cb = to_vox(ps.position_m[b]);
      const double ra = ps.radius_m[a] / vs, rb = ps.radius_m[b] / vs, dist = (cb - ca).norm();
      if (dist <= 0) continue;
      const double x = (dist * dist + ra * ra - rb * rb) / (2.0 * dist);
      const Vec3 point = ca + (cb - ca) * (x / dist);
      if (std::abs(point[o.axis] - slice) > 1.5) continue;
      const bool ambiguous = cs.flags[k] & kContactAmbiguous;
      cv::drawMarker(img, pixel(point), ambiguous ? cv::Scalar(0, 255, 255) : cv::Scalar(0, 255, 0),
                     ambiguous ? cv::MARKER_TILTED_CROSS : cv::MARKER_DIAMOND, static_cast<int>(6 * s), 1);
    }
  }
  Save(path, img);
}

void WriteHistogramPng(const Histogram& hist, const GreyLevels& levels, const std::string& path, int width,
                       int height) {
  CheckOption(width >= 100 && height >= 100, "histogram plot size", width, ">= 100 x 100 pixels");
  cv::Mat img(height, width, CV_8UC3, cv::Scalar(255, 255, 255));
  const int margin = 30;
  const double pw = width - 2 * margin, ph = height - 2 * margin;
  double cmax = 1.0;
  for (double c : hist.counts) cmax = std::max(cmax, c);
  const double lmax = std::log10(cmax + 1.0);
  auto xpix = [&](double g) { return margin + static_cast<int>((g - hist.lo) / (hist.hi - hist.lo) * pw); };
  std::vector<cv::Point> poly;
  for (std::size_t b = 0; b < hist.counts.size(); ++b) {
    const double y = std::log10(hist.counts[b] + 1.0) / lmax;
    poly.emplace_back(xpix(hist.BinCentre(b)), height - margin - static_cast<int>(y * ph));
  }
  if (poly.size() >= 2) cv::polylines(img, poly, false, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  cv::rectangle(img, cv::Point(margin, margin), cv::Point(width - margin, height - margin), cv::Scalar(128, 128, 128));
  auto vline = [&](double g, const cv::Scalar& colour, const std::string& label) {
    const int x = xpix(g);
    cv::line(img, cv::Point(x, margin), cv::Point(x, height - margin), colour, 1);
    cv::putText(img, label, cv::Point(x + 3, margin + 12), cv::FONT_HERSHEY_PLAIN, 0.9, colour, 1, cv::LINE_AA);
  };
  vline(levels.pore, cv::Scalar(255, 0, 0), "pore");
  vline(levels.solid, cv::Scalar(0, 0, 255), "solid");
  vline(levels.threshold, cv::Scalar(0, 160, 0), "threshold");
  cv::putText(img, "grey " + std::to_string(hist.lo) + " .. " + std::to_string(hist.hi) + ", log counts",
              cv::Point(margin, height - 8), cv::FONT_HERSHEY_PLAIN, 0.9, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  Save(path, img);
}

}  // namespace tomosinter
