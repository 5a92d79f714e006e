#include "dama/recon/optimisation.h"

#include <torch/serialize.h>

#include <cmath>

#include "dama/core/atomic_write.h"
#include "dama/core/error.h"
#include "dama/core/log.h"

namespace fs = std::filesystem;

namespace dama::recon {

StageOptimizer::StageOptimizer(std::vector<ParamGroup> groups, int iterations, double decay_to)
    : groups_(std::move(groups)), iterations_(std::max(1, iterations)), decay_to_(decay_to) {
  std::vector<torch::optim::OptimizerParamGroup> adam_groups;
  for (auto& g : groups_) {
    g.tensor->requires_grad_(true);
    adam_groups.emplace_back(
        std::vector<at::Tensor>{*g.tensor},
        std::make_unique<torch::optim::AdamOptions>(torch::optim::AdamOptions(g.lr).eps(1e-15)));
  }
  adam_ = std::make_unique<torch::optim::Adam>(std::move(adam_groups),
                                               torch::optim::AdamOptions(1e-3).eps(1e-15));
}

void StageOptimizer::step(int iteration) {
  const double t = std::min(1.0, static_cast<double>(iteration) / iterations_);
  auto& pg = adam_->param_groups();
  for (std::size_t i = 0; i < groups_.size(); ++i) {
    const double lr = groups_[i].decay ? groups_[i].lr * std::pow(decay_to_, t) : groups_[i].lr;
    static_cast<torch::optim::AdamOptions&>(pg[i].options()).lr(lr);
  }
  adam_->step();
}

void StageOptimizer::zero_grad() {
  adam_->zero_grad();
}

Checkpointer::Checkpointer(fs::path dir, bool resume) : dir_(std::move(dir)), resume_(resume) {}

bool Checkpointer::restore_finished(
    const std::string& stage,
    const std::vector<std::pair<std::string, at::Tensor*>>& tensors) const {
  const fs::path path = dir_ / (stage + ".done.pt");
  if (!resume_ || !fs::exists(path)) return false;
  torch::serialize::InputArchive ar;
  try {
    ar.load_from(path.string(), at::kCPU);
    for (const auto& [name, t] : tensors) {
      at::Tensor value;
      ar.read(name, value);
      *t = value;
    }
  } catch (const c10::Error& e) {
    throw Error(path.string(), std::string("unreadable checkpoint: ") + e.what_without_backtrace());
  }
  log_info("resume: ", stage, " already finished");
  return true;
}

int Checkpointer::restore(const std::string& stage, StageOptimizer& optimizer) const {
  const fs::path path = dir_ / (stage + ".pt");
  if (!resume_ || !fs::exists(path)) return 0;
  torch::serialize::InputArchive ar;
  at::Tensor iteration;
  try {
    // Parameters and Adam's moments onto the device the stage runs on, whichever it ran on.
    const auto& groups = optimizer.groups();
    ar.load_from(path.string(), groups.empty() ? at::kCPU : groups.front().tensor->device());
    ar.read("iteration", iteration);
    at::NoGradGuard no_grad;
    for (const auto& g : optimizer.groups()) {
      at::Tensor value;
      ar.read(g.name, value);
      require(value.sizes() == g.tensor->sizes(), path.string(),
              "checkpoint tensor '" + g.name + "' has another shape");
      g.tensor->copy_(value);
    }
    torch::serialize::InputArchive opt;
    ar.read("optimizer", opt);
    optimizer.adam().load(opt);
  } catch (const c10::Error& e) {
    throw Error(path.string(), std::string("unreadable checkpoint: ") + e.what_without_backtrace());
  }
  const int next = static_cast<int>(iteration.item<std::int64_t>());
  log_info("resume: ", stage, " from iteration ", next);
  return next;
}

void Checkpointer::save(const std::string& stage, int next_iteration,
                        StageOptimizer& optimizer) const {
  torch::serialize::OutputArchive ar;
  ar.write("iteration", at::tensor(static_cast<std::int64_t>(next_iteration)));
  for (const auto& g : optimizer.groups()) ar.write(g.name, g.tensor->detach().cpu());
  torch::serialize::OutputArchive opt;
  optimizer.adam().save(opt);
  ar.write("optimizer", opt);
  write_atomic(dir_ / (stage + ".pt"), [&](const fs::path& tmp) { ar.save_to(tmp.string()); });
}

void Checkpointer::save_finished(
    const std::string& stage,
    const std::vector<std::pair<std::string, at::Tensor*>>& tensors) const {
  torch::serialize::OutputArchive ar;
  for (const auto& [name, t] : tensors) ar.write(name, t->detach().cpu());
  write_atomic(dir_ / (stage + ".done.pt"), [&](const fs::path& tmp) { ar.save_to(tmp.string()); });
  std::error_code ec;
  fs::remove(dir_ / (stage + ".pt"), ec);
}

}  // namespace dama::recon
