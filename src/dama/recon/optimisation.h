#pragma once
// Optimisation plumbing shared by every stage: Adam over named parameter groups with an
// optional exponential learning-rate decay, and checkpoints that let a killed run resume to the
// same result (parameters + optimiser state + iteration; per-iteration randomness is derived
// from (seed, stage, iteration), so nothing else needs saving).
#include <torch/optim/adam.h>

#include <filesystem>
#include <memory>
#include <string>
#include <vector>

namespace dama::recon {

struct ParamGroup {
  std::string name;    // key in checkpoints
  at::Tensor* tensor;  // a leaf tensor, made to require grad
  double lr;
  bool decay = false;  // exponential decay to `decay_to` · lr over the stage
};

class StageOptimizer {
 public:
  StageOptimizer(std::vector<ParamGroup> groups, int iterations, double decay_to = 1e-3);
  // Sets this iteration's learning rates and applies one Adam step.
  void step(int iteration);
  void zero_grad();
  torch::optim::Adam& adam() { return *adam_; }
  const std::vector<ParamGroup>& groups() const { return groups_; }

 private:
  std::vector<ParamGroup> groups_;
  int iterations_;
  double decay_to_;
  std::unique_ptr<torch::optim::Adam> adam_;
};

// checkpoints/<stage>.pt (in progress) and checkpoints/<stage>.done.pt (finished), atomic; the
// parameters are written from the CPU and Adam's moments from their device, and every tensor is
// read onto the device the resumed stage runs on, so a run resumes on any device.
class Checkpointer {
 public:
  Checkpointer(std::filesystem::path dir, bool resume);

  // Finished stage: restores its tensors (on the CPU) and returns true (resume only).
  bool restore_finished(const std::string& stage,
                        const std::vector<std::pair<std::string, at::Tensor*>>& tensors) const;
  // Stage in progress: restores parameters and optimiser, returns the next iteration (0: fresh).
  int restore(const std::string& stage, StageOptimizer& optimizer) const;

  void save(const std::string& stage, int next_iteration, StageOptimizer& optimizer) const;
  void save_finished(const std::string& stage,
                     const std::vector<std::pair<std::string, at::Tensor*>>& tensors) const;
  bool resuming() const { return resume_; }

 private:
  std::filesystem::path dir_;
  bool resume_;
};

}  // namespace dama::recon
