#include "cluster/run/gpu_binding.h"

#include <gtest/gtest.h>
#include <mpi.h>

namespace satsplat::cluster {
namespace {

TEST(GpuBinding, NodeLocalRankModuloTheDeviceCount) {
  EXPECT_EQ(DeviceForLocalRank(0, 4), 0);
  EXPECT_EQ(DeviceForLocalRank(3, 4), 3);
  EXPECT_EQ(DeviceForLocalRank(5, 4), 1);
  // Slurm narrowed CUDA_VISIBLE_DEVICES to one GPU per task: every rank takes device 0.
  EXPECT_EQ(DeviceForLocalRank(7, 1), 0);
  EXPECT_EQ(DeviceForLocalRank(2, 0), -1);  // no device: CPU backend
}

TEST(GpuBinding, ASingletonRankIsNodeLocalRankZero) {
  MPI_Init(nullptr, nullptr);
  const GpuBinding b = BindGpu(MPI_COMM_WORLD);
  EXPECT_EQ(b.local_rank, 0);
  EXPECT_EQ(b.local_size, 1);
  EXPECT_EQ(b.device, DeviceForLocalRank(0, b.devices));
  EXPECT_NE(b.Describe().find("node-local rank 0 of 1"), std::string::npos);
  MPI_Finalize();
}

}  // namespace
}  // namespace satsplat::cluster
