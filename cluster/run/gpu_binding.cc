#include "cluster/run/gpu_binding.h"

#include <fmt/format.h>

#ifdef SATSPLAT_WITH_CUDA_RUNTIME
#include <cuda_runtime_api.h>
#endif

namespace satsplat::cluster {

int DeviceForLocalRank(int local_rank, int devices) { return devices > 0 ? local_rank % devices : -1; }

std::string GpuBinding::Describe() const {
  if (device < 0) return fmt::format("node-local rank {} of {}: no CUDA device, CPU backend", local_rank, local_size);
  return fmt::format("node-local rank {} of {}: CUDA device {} of {}", local_rank, local_size, device, devices);
}

GpuBinding BindGpu(MPI_Comm comm) {
  GpuBinding b;
  MPI_Comm node;
  MPI_Comm_split_type(comm, MPI_COMM_TYPE_SHARED, 0, MPI_INFO_NULL, &node);
  MPI_Comm_rank(node, &b.local_rank);
  MPI_Comm_size(node, &b.local_size);
  MPI_Comm_free(&node);
#ifdef SATSPLAT_WITH_CUDA_RUNTIME
  int count = 0;
  if (cudaGetDeviceCount(&count) == cudaSuccess) b.devices = count;
  b.device = DeviceForLocalRank(b.local_rank, b.devices);
  if (b.device >= 0 && cudaSetDevice(b.device) != cudaSuccess) b.device = -1;
#endif
  return b;
}

}  // namespace satsplat::cluster
