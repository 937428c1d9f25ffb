// ITK-backed denoising (the only ITK use of segmentation; ITK stays private to this file).
#include <itkDiscreteGaussianImageFilter.h>
#include <itkImage.h>
#include <itkImportImageFilter.h>
#include <itkMedianImageFilter.h>

#include <algorithm>

#include "segmentation/filters.h"

namespace tomosinter {
namespace {

using ItkImage = itk::Image<float, 3>;

ItkImage::Pointer Wrap(const VolumeF32& v) {
  auto import = itk::ImportImageFilter<float, 3>::New();
  ItkImage::SizeType size;
  size[0] = static_cast<itk::SizeValueType>(v.nx());
  size[1] = static_cast<itk::SizeValueType>(v.ny());
  size[2] = static_cast<itk::SizeValueType>(v.nz());
  ItkImage::IndexType start;
  start.Fill(0);
  ItkImage::RegionType region(start, size);
  import->SetRegion(region);
  // ITK only reads the buffer (the filter does not own it).
  import->SetImportPointer(const_cast<float*>(v.data()), static_cast<itk::SizeValueType>(v.size()), false);
  import->Update();
  ItkImage::Pointer out = import->GetOutput();
  out->DisconnectPipeline();
  return out;
}

VolumeF32 Unwrap(const ItkImage* img, const VolumeF32& like) {
  VolumeF32 out(like.shape(), 0.0f, like.voxel_size_m());
  out.set_origin_m(like.origin_m());
  std::copy(img->GetBufferPointer(), img->GetBufferPointer() + like.size(), out.data());
  return out;
}

}  // namespace

VolumeF32 Denoise(const VolumeF32& v, const DenoiseOptions& options) {
  options.Check();
  if (options.method == "none" || v.empty()) return v;
  auto input = Wrap(v);
  if (options.method == "median") {
    auto filter = itk::MedianImageFilter<ItkImage, ItkImage>::New();
    ItkImage::SizeType radius;
    radius.Fill(static_cast<itk::SizeValueType>(options.median_radius_vox));
    filter->SetRadius(radius);
    filter->SetInput(input);
    filter->Update();
    return Unwrap(filter->GetOutput(), v);
  }
  auto filter = itk::DiscreteGaussianImageFilter<ItkImage, ItkImage>::New();
  filter->SetVariance(options.sigma_vox * options.sigma_vox);
  filter->SetUseImageSpacingOff();
  filter->SetMaximumKernelWidth(64);
  filter->SetInput(input);
  filter->Update();
  return Unwrap(filter->GetOutput(), v);
}

}  // namespace tomosinter
