#pragma once
// Rank -> GPU binding (docs/architecture.md, "Distribution: plan, run, mosaic (tiling, cluster, mosaic)"): each
// rank takes the GPU of its node-local rank modulo the node's device count (MPI_Comm_split_type SHARED), device 0
// where the scheduler already narrowed CUDA_VISIBLE_DEVICES to one device per task. Without CUDA (or without a
// device) the rank runs on the CPU.

#include <mpi.h>

#include <string>

namespace satsplat::cluster {

struct GpuBinding {
  int local_rank = 0, local_size = 1;
  int devices = 0;  // CUDA devices this rank sees
  int device = -1;  // bound device, -1: CPU backend
  std::string Describe() const;
};

// Binds (cudaSetDevice) when built with the CUDA runtime and a device is visible.
GpuBinding BindGpu(MPI_Comm comm);

// The device for a node-local rank: local_rank modulo devices, -1 without devices.
int DeviceForLocalRank(int local_rank, int devices);

}  // namespace satsplat::cluster
